"""``gazeassist detect`` and ``gazeassist bench events``: fixation/saccade detection (events/)."""
