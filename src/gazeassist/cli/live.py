"""``gazeassist live`` and ``gazeassist bench live``: live streams (live/)."""
