"""Fiducial tag detection in world-camera frames (OpenCV's ``cv2.aruco``).

:class:`TagDetector` wraps ``cv2.aruco.ArucoDetector`` with the AprilTag dictionaries and
sub-pixel corner refinement. Corners come in OpenCV's order: top-left, top-right,
bottom-right, bottom-left of the marker as ``cv2.aruco.generateImageMarker`` draws it
(the official AprilTag tag36h11 sheet prints each marker turned by half a turn against
that image, so there corner 0 is the printed square's bottom-right; a test pins this).
Pixels are image pixels of the *distorted* image, origin top-left.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gazeassist.base.errors import GazeassistError
from gazeassist.scene.layout import FAMILIES


@dataclass(frozen=True)
class TagDetections:
    """Tags found in one frame.

    Attributes
    ----------
    ids: (n,) int tag ids, ascending.
    corners_px: (n, 4, 2) corner pixels, OpenCV order (see the module docstring).
    """

    ids: np.ndarray
    corners_px: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)

    @classmethod
    def empty(cls) -> "TagDetections":
        return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 4, 2)))


def to_gray(image: np.ndarray) -> np.ndarray:
    """A uint8 grey image from a grey, BGR or BGRA frame."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
    elif img.ndim == 3 and img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim != 2:
        raise GazeassistError(f"expected a grey or colour image, got an array of shape {np.shape(image)}")
    if img.dtype != np.uint8:
        img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return img


class TagDetector:
    """Detect AprilTag (or other ``cv2.aruco``) markers of one family.

    Parameters
    ----------
    family: a key of :data:`gazeassist.scene.layout.FAMILIES` (default ``tag36h11``).
    refine: corner refinement, ``"subpix"`` (default: corner-of-gradient search around each
        corner, windows of ``refine_win_px``), ``"apriltag"``, ``"contour"`` or ``"none"``.
    refine_win_px: half size of the sub-pixel refinement window, pixels.
    ids: only keep these tag ids (default: all); a layout's ids drop spurious decodes.
    """

    _REFINE = {
        "none": cv2.aruco.CORNER_REFINE_NONE,
        "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
        "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
        "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
    }

    def __init__(self, family: str = "tag36h11", *, refine: str = "subpix", refine_win_px: int = 4, ids=None) -> None:
        if family not in FAMILIES:
            raise GazeassistError(f"unknown tag family '{family}' (known: {', '.join(FAMILIES)})", column="family")
        if refine not in self._REFINE:
            raise GazeassistError(f"unknown corner refinement '{refine}' (known: {', '.join(self._REFINE)})", column="refine")
        self.family = family
        self.refine = refine
        self.refine_win_px = int(refine_win_px)
        self.ids = None if ids is None else frozenset(int(i) for i in ids)
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = self._REFINE[refine]
        params.cornerRefinementWinSize = self.refine_win_px
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, FAMILIES[family]))
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)
        #: Decodes of ids outside ``ids`` dropped so far (counted, not silently lost).
        self.n_foreign = 0

    def detect(self, image: np.ndarray) -> TagDetections:
        """Tags in one frame (grey or BGR uint8). Duplicate ids in a frame are both dropped."""
        corners, ids, _ = self._detector.detectMarkers(to_gray(image))
        if ids is None or len(ids) == 0:
            return TagDetections.empty()
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
        keep = np.ones(len(ids), dtype=bool)
        if self.ids is not None:
            foreign = np.array([int(i) not in self.ids for i in ids])
            self.n_foreign += int(foreign.sum())
            keep &= ~foreign
        # An id seen twice in one frame is a misdecode of one of them; neither can be trusted.
        uniq, counts = np.unique(ids, return_counts=True)
        keep &= ~np.isin(ids, uniq[counts > 1])
        order = np.argsort(ids[keep], kind="stable")
        return TagDetections(ids[keep][order], c[keep][order])
