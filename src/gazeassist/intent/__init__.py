"""Intent: what the user wants, from gaze and joystick (goal beliefs and their fusion); core layer."""
