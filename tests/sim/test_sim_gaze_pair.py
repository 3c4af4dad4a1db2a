"""Gaze in a two-box scene (issue 19): worried looks go to the box the user knows is precarious,
casual looks to either, and the honesty control (kind link 0) keeps gaze unrelated to which one it is.

A scripted scene (no physics): the fork moves from a start to the goal between two boxes, 5 cm
either side of the straight way at its middle; the context gives each box's clearance (the
fork's distance to its surface) and whether the user knows it is precarious. Which box is
precarious is swapped across seeds, so a side preference cannot pass for concern. Shares are
measured from the fixations the generators produce, not read from their parameters.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gazeassist.sim.gaze_model import GazeContext, GazeModel, GazeParams
from gazeassist.sim.gaze_taskstate import TaskStateGazeModel

sys.path.insert(0, str(Path(__file__).parent))
from test_sim_gaze_taskstate import EYE, GOAL, START, drive  # noqa: E402
from test_sim_gaze_taskstate_obstacle import HALF_M, scripted_pose, study_like_user  # noqa: E402

_MID = START + 0.5 * (GOAL - START)
_SIDE = np.array([GOAL[1] - START[1], -(GOAL[0] - START[0]), 0.0])
_SIDE /= np.linalg.norm(_SIDE)
#: The two boxes, 5 cm (plus their half-width) either side of the straight way at its middle.
BOXES = {"obstacle": np.array([*(_MID[:2] + (0.05 + HALF_M) * _SIDE[:2]), 0.07]),
         "obstacle_2": np.array([*(_MID[:2] - (0.05 + HALF_M) * _SIDE[:2]), 0.07])}


def pair_trial(model, *, precarious: str, duration_s: float = 9.0, planning_s: float = 1.6):
    """The scripted trial with both boxes; ``precarious`` names the one the user knows is precarious."""
    def ctx(t):
        tool, phase, resume, pts = scripted_pose(t, duration_s, planning_s)
        pts.update(BOXES)
        boxes = tuple((n, n == precarious, max(float(np.linalg.norm(tool - c)) - HALF_M, 0.0)) for n, c in BOXES.items())
        return GazeContext(t, EYE, pts, phase, 0, "morsel_0", resume_at_s=resume, obstacles=boxes)

    return drive(model, ctx, duration_s=duration_s, planning_s=planning_s)


def box_looks(*, link: float, generator: str = "taskstate", n_users: int = 6, n_seeds: int = 4, gaze_edit=None) -> dict:
    """Fixations on the precarious box and on the safe box, per user (summed over seeds, the
    precarious one alternating between the two boxes)."""
    out = {"precarious": [], "safe": []}
    for k in range(n_users):
        gaze, ts = study_like_user(k, link=link)
        if gaze_edit is not None:
            gaze = gaze_edit(gaze)
        pre = safe = 0
        for s in range(n_seeds):
            rng = np.random.default_rng([k, s])
            model = TaskStateGazeModel(gaze, rng, taskstate=ts) if generator == "taskstate" else GazeModel(gaze, rng)
            prec_name = "obstacle" if s % 2 == 0 else "obstacle_2"
            fx = pair_trial(model, precarious=prec_name)
            pre += sum(f.target == prec_name for f in fx)
            safe += sum(f.target in BOXES and f.target != prec_name for f in fx)
        out["precarious"].append(pre)
        out["safe"].append(safe)
    return {k: np.asarray(v) for k, v in out.items()}


def _share(looks: dict) -> float:
    """Pooled share of box fixations that went to the precarious box."""
    n = looks["precarious"].sum() + looks["safe"].sum()
    return float(looks["precarious"].sum() / n) if n else float("nan")


@pytest.fixture(scope="module")
def taskstate_looks():
    return {"linked": box_looks(link=1.0), "unrelated": box_looks(link=0.0)}


def test_linked_gaze_goes_to_the_precarious_box_more_than_unrelated_gaze(taskstate_looks):
    linked, unrelated = _share(taskstate_looks["linked"]), _share(taskstate_looks["unrelated"])
    print(f"share of box fixations on the precarious box: linked {linked:.2f}, unrelated {unrelated:.2f}")
    assert linked > 0.75
    assert linked > unrelated + 0.2
    # per user too, for every user who looked at a box at all
    lk = taskstate_looks["linked"]
    looked = (lk["precarious"] + lk["safe"]) > 0
    assert looked.sum() >= 4 and (lk["precarious"][looked] > lk["safe"][looked]).all()


def test_unrelated_gaze_does_not_tell_the_boxes_apart(taskstate_looks):
    u = taskstate_looks["unrelated"]
    assert u["precarious"].sum() > 10 and u["safe"].sum() > 10  # both boxes are looked at, a lot
    assert 0.35 < _share(u) < 0.65


def test_linked_users_still_glance_at_the_safe_box(taskstate_looks):
    """Looking at a box is not by itself concern: the safe box draws casual looks under linked gaze too."""
    assert taskstate_looks["linked"]["safe"].sum() > 0


def test_casual_looks_alone_go_to_both_boxes():
    """Users who never worry (worry weight 0) still glance at boxes near the path, either one."""
    calm = box_looks(link=1.0, n_users=4, n_seeds=4,
                     gaze_edit=lambda g: replace(g, obstacle_worry_weight=0.0, obstacle_weight=0.3))
    assert calm["precarious"].sum() > 0 and calm["safe"].sum() > 0
    assert 0.3 < _share(calm) < 0.7


def test_the_glance_generator_links_the_same_way():
    """The named ``glance`` variant: worried looks (when close) only at the precarious box when linked."""
    linked = box_looks(link=1.0, generator="glance", n_users=4, n_seeds=4)
    unrelated = box_looks(link=0.0, generator="glance", n_users=4, n_seeds=4)
    assert _share(linked) > _share(unrelated) + 0.2
    assert 0.3 < _share(unrelated) < 0.7
