"""Goals of a manipulation task: named target poses of the tool (for eating, a morsel's spearing pose).

A :class:`Goal` is one thing the user may want: one or more target poses of the tool
(fork tip position in metres and tool orientation as a unit quaternion (x, y, z, w),
robot base frame) and the scene keypoint that marks it, so gaze labels (which refer to
keypoints) can be tied to goals. Several poses mean "any of these will do" (a morsel
speared from several headings); goal inference takes the soft-min over them.

A :class:`GoalSet` is the ordered, immutable set of candidate goals of a trial. Its dict
form is the canonical ``goals.json`` (DESIGN.md)::

    {"<name>": {"poses": [{"position_m": [x, y, z], "rotation_xyzw": [x, y, z, w]}, ...],
                "keypoint": "<keypoint name>"}, ...}

Validation raises :class:`~gazeassist.base.errors.GazeassistError` naming the file (when
known) and the field, e.g. ``column='morsel_1.poses[0].rotation_xyzw'``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from gazeassist.base.errors import GazeassistError

#: A quaternion whose norm differs from 1 by more than this is rejected (not re-normalised):
#: such a value is a mistake (wrong order, degrees), not rounding.
UNIT_QUATERNION_TOL = 1e-3


def _fail(msg: str, field: str, source: str | Path | None) -> GazeassistError:
    return GazeassistError(msg, file=source, column=field)


def _check_positions(name: str, positions_m: Any, source) -> np.ndarray:
    try:
        p = np.array(positions_m, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail("positions must be numbers", f"{name}.poses", source) from None
    if p.ndim == 1 and p.size == 3:
        p = p[None]
    if p.size == 0:
        raise _fail(f"goal '{name}' has no poses", f"{name}.poses", source)
    if p.ndim != 2 or p.shape[1] != 3:
        raise _fail(f"positions must be (k, 3) metres, got shape {p.shape}", f"{name}.poses", source)
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if bad.size:
        raise _fail("position is not finite", f"{name}.poses[{bad[0]}].position_m", source)
    return p


def _check_rotations(name: str, rotations_xyzw: Any, k: int, source) -> np.ndarray:
    try:
        q = np.array(rotations_xyzw, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail("rotations must be numbers", f"{name}.poses", source) from None
    if q.ndim == 1 and q.size == 4:
        q = q[None]
    if q.ndim != 2 or q.shape != (k, 4):
        raise _fail(f"rotations must be ({k}, 4) quaternions (x, y, z, w), got shape {q.shape}", f"{name}.poses", source)
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(~np.isfinite(norms) | (np.abs(norms - 1.0) > UNIT_QUATERNION_TOL))
    if bad.size:
        i = int(bad[0])
        raise _fail(
            f"rotation {q[i].tolist()} is not a unit quaternion (x, y, z, w) (norm {norms[i]:.4g})",
            f"{name}.poses[{i}].rotation_xyzw",
            source,
        )
    return q / norms[:, None]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Goal:
    """One candidate goal.

    Attributes
    ----------
    name: e.g. ``"morsel_1"``.
    positions_m: (k, 3) target fork-tip positions, robot base frame, m (read-only).
    rotations_xyzw: (k, 4) target tool orientations, unit quaternions (x, y, z, w), base
        frame (read-only; normalised).
    keypoint: the scene keypoint that marks this goal (gaze labels refer to it).

    A (3,) position and a (4,) quaternion are accepted for a single pose.
    """

    name: str
    positions_m: np.ndarray
    rotations_xyzw: np.ndarray
    keypoint: str

    def __post_init__(self) -> None:
        self._validate(None)

    def _validate(self, source) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise _fail("goal name must be a non-empty string", "name", source)
        if not isinstance(self.keypoint, str) or not self.keypoint:
            raise _fail("keypoint must be a non-empty string", f"{self.name}.keypoint", source)
        p = _check_positions(self.name, self.positions_m, source)
        q = _check_rotations(self.name, self.rotations_xyzw, len(p), source)
        object.__setattr__(self, "positions_m", _frozen(p))
        object.__setattr__(self, "rotations_xyzw", _frozen(q))

    @property
    def n_poses(self) -> int:
        """Number of target poses k."""
        return len(self.positions_m)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Goal):
            return NotImplemented
        return (
            self.name == other.name
            and self.keypoint == other.keypoint
            and np.array_equal(self.positions_m, other.positions_m)
            and np.array_equal(self.rotations_xyzw, other.rotations_xyzw)
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    def __reduce__(self):
        # rebuilt through __init__ so the copy is checked and read-only too (pickling for
        # worker processes)
        return (Goal, (self.name, np.array(self.positions_m), np.array(self.rotations_xyzw), self.keypoint))


class GoalSet:
    """Ordered, immutable set of goals with unique names.

    Parameters
    ----------
    goals: the goals, in the order beliefs list them.
    source: file the goals came from, for error messages.

    Raises
    ------
    GazeassistError
        No goals, or two goals with the same name.
    """

    def __init__(self, goals, *, source: str | Path | None = None) -> None:
        goals = tuple(goals)
        if not goals:
            raise _fail("a goal set needs at least one goal", "goals", source)
        seen: set[str] = set()
        for g in goals:
            if not isinstance(g, Goal):
                raise TypeError(f"GoalSet takes Goal objects, got {type(g).__name__}")
            if g.name in seen:
                raise _fail(f"duplicate goal name '{g.name}'", g.name, source)
            seen.add(g.name)
        self._goals = goals
        self._index = {g.name: i for i, g in enumerate(goals)}
        self.source = None if source is None else str(source)

    @property
    def goals(self) -> tuple[Goal, ...]:
        return self._goals

    @property
    def names(self) -> list[str]:
        """Goal names, in order."""
        return [g.name for g in self._goals]

    @property
    def keypoints(self) -> list[str]:
        """Each goal's keypoint, in goal order."""
        return [g.keypoint for g in self._goals]

    def __len__(self) -> int:
        return len(self._goals)

    def __iter__(self) -> Iterator[Goal]:
        return iter(self._goals)

    def __getitem__(self, i: int) -> Goal:
        return self._goals[i]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GoalSet):
            return NotImplemented
        return self._goals == other._goals

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"GoalSet({', '.join(f'{g.name}[{g.n_poses}]' for g in self._goals)})"

    def by_name(self, name: str) -> Goal:
        """The goal called ``name``; ``KeyError`` naming the known goals otherwise."""
        try:
            return self._goals[self._index[name]]
        except KeyError:
            raise KeyError(f"no goal '{name}' (have {self.names})") from None

    def index(self, name: str) -> int:
        """Position of goal ``name`` in :attr:`names`."""
        self.by_name(name)
        return self._index[name]

    def stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All poses of all goals as arrays, for vectorised costs.

        Returns
        -------
        (positions_m (P, 3), rotations_xyzw (P, 4), goal_index (P,) int): P = total number
        of poses; ``goal_index[p]`` is the goal (index into :attr:`goals`) pose p belongs to.
        """
        pos = np.concatenate([g.positions_m for g in self._goals])
        rot = np.concatenate([g.rotations_xyzw for g in self._goals])
        idx = np.repeat(np.arange(len(self._goals)), [g.n_poses for g in self._goals])
        return pos, rot, idx

    # ------------------------------------------------------------------ dict form
    def to_dict(self) -> dict:
        """The ``goals.json`` form (plain lists and strings, goal order kept)."""
        return {
            g.name: {
                "poses": [
                    {"position_m": p.tolist(), "rotation_xyzw": q.tolist()}
                    for p, q in zip(g.positions_m, g.rotations_xyzw)
                ],
                "keypoint": g.keypoint,
            }
            for g in self._goals
        }

    @classmethod
    def from_dict(cls, d: Mapping, *, source: str | Path | None = None) -> "GoalSet":
        """Build from the ``goals.json`` form; errors name ``source`` and the field."""
        if not isinstance(d, Mapping):
            raise _fail(f"goals must be an object of named goals, got {type(d).__name__}", "goals", source)
        return cls([_goal_from_dict(name, entry, source) for name, entry in d.items()], source=source)


def _goal_from_dict(name: Any, entry: Any, source) -> Goal:
    if not isinstance(name, str) or not name:
        raise _fail("goal name must be a non-empty string", "goals", source)
    if not isinstance(entry, Mapping):
        raise _fail("a goal must be an object with 'poses' and 'keypoint'", name, source)
    poses = entry.get("poses")
    if poses is None:
        raise _fail(f"goal '{name}' has no 'poses'", f"{name}.poses", source)
    if not isinstance(poses, (list, tuple)):
        raise _fail("'poses' must be a list of {position_m, rotation_xyzw}", f"{name}.poses", source)
    if not poses:
        raise _fail(f"goal '{name}' has no poses", f"{name}.poses", source)
    pos, rot = [], []
    for i, pose in enumerate(poses):
        field = f"{name}.poses[{i}]"
        if not isinstance(pose, Mapping):
            raise _fail("a pose must be an object {position_m, rotation_xyzw}", field, source)
        for key, n in (("position_m", 3), ("rotation_xyzw", 4)):
            v = pose.get(key)
            if not isinstance(v, (list, tuple)) or len(v) != n or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
            ):
                raise _fail(f"'{key}' must be a list of {n} numbers, got {v!r}", f"{field}.{key}", source)
        pos.append(pose["position_m"])
        rot.append(pose["rotation_xyzw"])
    keypoint = entry.get("keypoint")
    if not isinstance(keypoint, str) or not keypoint:
        raise _fail(f"goal '{name}' needs a 'keypoint' name", f"{name}.keypoint", source)
    try:
        return Goal(name, pos, rot, keypoint)
    except GazeassistError as e:  # name the file too
        raise GazeassistError(e.reason, file=source, column=e.column) from None
