"""Shared autonomy (DESIGN.md ``assist/``): user input and beliefs -> assisted twist.

Today it holds the modal joystick mapping D(u) (:mod:`gazeassist.assist.modal`), which the
simulated user, a real joystick and the assistance policies share.
"""
