"""Reading and writing recordings: canonical files, camera files, vendor formats."""

from gazeassist.io.camera_files import load_camera, save_camera
from gazeassist.io.canonical import (
    read_events,
    read_fixations,
    read_gaze,
    read_joystick,
    read_keypoints,
    read_robot,
    read_table,
    write_events,
    write_fixations,
    write_gaze,
    write_joystick,
    write_keypoints,
    write_robot,
    write_table,
)

__all__ = [
    "load_camera",
    "read_events",
    "read_fixations",
    "read_gaze",
    "read_joystick",
    "read_keypoints",
    "read_robot",
    "read_table",
    "save_camera",
    "write_events",
    "write_fixations",
    "write_gaze",
    "write_joystick",
    "write_keypoints",
    "write_robot",
    "write_table",
]
