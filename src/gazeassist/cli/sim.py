"""``gazeassist demo``, ``gazeassist simulate`` and ``gazeassist bench sim``: the simulated eating task (sim/, study/, report/)."""
