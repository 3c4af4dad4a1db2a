"""Benchmark drivers behind ``gazeassist bench ...``: speed measured side by side with an
in-run baseline (ratios, not absolute times), and accuracy on real and synthetic data.

A composer like ``study/``: it may import any layer; nothing imports it but the CLI.
"""
