"""Intent (DESIGN.md ``intent/``): what the user wants and fears, from gaze and joystick."""
