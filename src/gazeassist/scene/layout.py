"""Tag layouts and scene object files (TOML): where the markers and the known objects are.

A tag layout says which marker family is on the table, the edge length of the markers'
black square and the pose of every tag in the robot base frame. Each tag's own frame is
OpenCV's marker frame: origin at the centre of the black square, x to the marker's right,
y to its top (as the marker is drawn by ``cv2.aruco.generateImageMarker``), z out of the
face toward the viewer. Corner ``k`` of a detection (OpenCV order: top-left, top-right,
bottom-right, bottom-left of the canonical marker image) is then at
``(-s/2, s/2), (s/2, s/2), (s/2, -s/2), (-s/2, -s/2)`` in that frame (s = edge length).

Layout file (``tags.toml``)::

    family = "tag36h11"
    edge_m = 0.045            # black square, outer edge
    frame = "robot_base"
    [[tag]]
    id = 0
    position_m = [0.1, -0.3, 0.0]
    rotation_xyzw = [0.0, 0.0, 0.0, 1.0]   # tag frame -> base frame

Scene file (``scene.toml``): fixed objects by name, base frame::

    [objects.morsel_0]
    position_m = [0.01, -0.43, 0.015]
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: Marker families and their OpenCV dictionaries (``cv2.aruco.DICT_*`` names).
FAMILIES = {
    "tag36h11": "DICT_APRILTAG_36h11",
    "tag25h9": "DICT_APRILTAG_25h9",
    "tag16h5": "DICT_APRILTAG_16h5",
    "tag36h10": "DICT_APRILTAG_36h10",
}


def tag_corners_local(edge_m: float) -> np.ndarray:
    """(4, 3) corners of a tag in its own frame, OpenCV's detection order, m."""
    h = edge_m / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True)
class TagLayout:
    """Marker family, edge length and the pose of each tag in the robot base frame.

    Attributes
    ----------
    family: marker family (a key of :data:`FAMILIES`).
    edge_m: edge of the black square, m.
    ids: (n,) tag ids.
    positions_m: (n, 3) tag centres, base frame, m.
    rotations_xyzw: (n, 4) tag frame -> base frame rotations, (x, y, z, w).
    """

    family: str
    edge_m: float
    ids: np.ndarray
    positions_m: np.ndarray
    rotations_xyzw: np.ndarray
    _index: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise GazeassistError(f"unknown tag family '{self.family}' (known: {', '.join(FAMILIES)})", column="family")
        if not np.isfinite(self.edge_m) or self.edge_m <= 0:
            raise GazeassistError(f"tag edge must be a positive length in m, got {self.edge_m}", column="edge_m")
        ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        pos = np.asarray(self.positions_m, dtype=np.float64).reshape(len(ids), 3)
        rot = Rotation.from_quat(np.asarray(self.rotations_xyzw, dtype=np.float64).reshape(len(ids), 4)).as_quat()
        if len(np.unique(ids)) != len(ids):
            raise GazeassistError("tag ids must be unique in a layout", column="id")
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "positions_m", pos)
        object.__setattr__(self, "rotations_xyzw", rot)
        self._index.update({int(i): k for k, i in enumerate(ids)})

    def __len__(self) -> int:
        return len(self.ids)

    def index(self, tag_id: int) -> int | None:
        """Row of ``tag_id`` in the layout, or ``None`` when the layout does not have it."""
        return self._index.get(int(tag_id))

    def corners_m(self, tag_ids: np.ndarray | None = None) -> np.ndarray:
        """(k, 4, 3) corners of the given tags (default: all), base frame, OpenCV detection order."""
        rows = np.arange(len(self.ids)) if tag_ids is None else np.array([self._index[int(i)] for i in tag_ids], dtype=int)
        local = tag_corners_local(self.edge_m)
        R = Rotation.from_quat(self.rotations_xyzw[rows]).as_matrix()
        return np.einsum("nij,kj->nki", R, local) + self.positions_m[rows, None, :]

    def to_toml(self) -> str:
        """The layout file's text."""
        lines = [f'family = "{self.family}"', f"edge_m = {self.edge_m!r}", 'frame = "robot_base"', ""]
        for i, p, q in zip(self.ids, self.positions_m, self.rotations_xyzw):
            lines += [
                "[[tag]]",
                f"id = {int(i)}",
                "position_m = [" + ", ".join(f"{v:.9g}" for v in p) + "]",
                "rotation_xyzw = [" + ", ".join(f"{v:.12g}" for v in q) + "]",
                "",
            ]
        return "\n".join(lines)


def _load_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise GazeassistError("file not found", file=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise GazeassistError(f"not valid TOML: {exc}", file=path) from None


def _vector(value, n: int, path: Path, where: str, column: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        v = np.array([])
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise GazeassistError(f"{where}: '{column}' must be {n} finite numbers, got {value!r}", file=path, column=column)
    return v


def read_tag_layout(path: str | Path) -> TagLayout:
    """Read a tag layout TOML file (see the module docstring)."""
    path = Path(path)
    raw = _load_toml(path)
    family = raw.get("family", "tag36h11")
    frame = raw.get("frame", "robot_base")
    if frame != "robot_base":
        raise GazeassistError(f"tag poses must be given in the robot base frame (frame = \"robot_base\"), got {frame!r}", file=path, column="frame")
    if "edge_m" not in raw:
        raise GazeassistError("missing 'edge_m' (edge of the tags' black square, m)", file=path, column="edge_m")
    tags = raw.get("tag", [])
    if not isinstance(tags, list) or not tags:
        raise GazeassistError("no [[tag]] entries", file=path, column="tag")
    ids, pos, rot = [], [], []
    for k, t in enumerate(tags, start=1):
        where = f"tag entry {k}"
        if not isinstance(t, dict) or "id" not in t:
            raise GazeassistError(f"{where}: missing 'id'", file=path, column="id")
        if not isinstance(t["id"], int) or t["id"] < 0:
            raise GazeassistError(f"{where}: 'id' must be a non-negative integer, got {t['id']!r}", file=path, column="id")
        ids.append(t["id"])
        pos.append(_vector(t.get("position_m"), 3, path, where, "position_m"))
        q = _vector(t.get("rotation_xyzw", [0.0, 0.0, 0.0, 1.0]), 4, path, where, "rotation_xyzw")
        if abs(np.linalg.norm(q) - 1.0) > 1e-3:
            raise GazeassistError(f"{where}: 'rotation_xyzw' is not a unit quaternion (norm {np.linalg.norm(q):.4f})", file=path, column="rotation_xyzw")
        rot.append(q)
    try:
        edge = float(raw["edge_m"])
    except (TypeError, ValueError):
        raise GazeassistError(f"'edge_m' must be a number, got {raw['edge_m']!r}", file=path, column="edge_m") from None
    try:
        return TagLayout(family=str(family), edge_m=edge, ids=np.array(ids), positions_m=np.array(pos), rotations_xyzw=np.array(rot))
    except GazeassistError as exc:
        raise GazeassistError(exc.reason, file=path, column=exc.column) from None


def write_tag_layout(layout: TagLayout, path: str | Path) -> Path:
    """Write a tag layout TOML file; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(layout.to_toml(), encoding="utf-8")
    return path


def read_scene_objects(path: str | Path) -> dict[str, np.ndarray]:
    """Fixed scene objects ``{name: position_m (3,)}`` (base frame, m) from a scene TOML file."""
    path = Path(path)
    raw = _load_toml(path)
    objs = raw.get("objects")
    if not isinstance(objs, dict) or not objs:
        raise GazeassistError("no [objects.<name>] tables", file=path, column="objects")
    out = {}
    for name, entry in objs.items():
        if not isinstance(entry, dict):
            raise GazeassistError(f"objects.{name} must be a table with 'position_m'", file=path, column=name)
        out[str(name)] = _vector(entry.get("position_m"), 3, path, f"objects.{name}", "position_m")
    return out


def write_scene_objects(objects: dict[str, np.ndarray], path: str | Path) -> Path:
    """Write ``{name: position_m}`` as a scene TOML file; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["# Fixed scene objects, robot base frame, m.", ""]
    for name, p in objects.items():
        lines += [f"[objects.{name}]", "position_m = [" + ", ".join(f"{float(v):.9g}" for v in np.asarray(p).ravel()) + "]", ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
