"""Reading and writing recordings: canonical files, camera files, vendor formats."""

from gazeassist.io.camera_files import load_camera, save_camera
from gazeassist.io.goals import read_goals, write_goals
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
    "read_goals",
    "read_joystick",
    "read_keypoints",
    "read_robot",
    "read_table",
    "save_camera",
    "write_events",
    "write_fixations",
    "write_gaze",
    "write_goals",
    "write_joystick",
    "write_keypoints",
    "write_robot",
    "write_table",
]

# Vendor recordings (Pupil, Neon, Tobii, HARMONIC), format detection, summary, convert.
from gazeassist.io.formats import FORMATS, Recording, convert, detect_format, read_recording, summarize  # noqa: E402
from gazeassist.io.harmonic import read_harmonic_run  # noqa: E402
from gazeassist.io.neon import read_neon_export  # noqa: E402
from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA, projection_residual_px, read_pupil_export  # noqa: E402
from gazeassist.io.pupil_recording import read_pupil_recording  # noqa: E402
from gazeassist.io.tobii import read_tobii_g2, read_tobii_g3  # noqa: E402

__all__ += [
    "FORMATS",
    "PUPIL_CORE_DEFAULT_CAMERA",
    "Recording",
    "convert",
    "detect_format",
    "projection_residual_px",
    "read_harmonic_run",
    "read_neon_export",
    "read_pupil_export",
    "read_pupil_recording",
    "read_recording",
    "read_tobii_g2",
    "read_tobii_g3",
    "summarize",
]
