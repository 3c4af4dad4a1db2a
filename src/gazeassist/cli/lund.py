"""``gazeassist bench lund``: event detection against the human-labelled Lund 2013 data."""
