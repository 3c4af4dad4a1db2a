"""``gazeassist label`` and ``gazeassist bench labeling``: semantic gaze labeling (labeling/)."""
