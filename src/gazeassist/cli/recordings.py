"""``gazeassist info`` and ``gazeassist convert``: real recordings (io/)."""
