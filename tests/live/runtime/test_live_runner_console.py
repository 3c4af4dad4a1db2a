"""The console shows the assistance loop live: the runner's frames carry belief, concern and β, safety and the stick."""

from __future__ import annotations

import msgpack
import zmq
from live_testutil import make_rig, wait_for


def test_runner_frames_carry_belief_concern_beta_and_safety(tmp_path):
    from gazeassist.loop import LoopConfig, ObstacleConfig

    ctx = zmq.Context.instance()
    cfg = LoopConfig(obstacle=ObstacleConfig(concern="gaze"))
    rig = make_rig(tmp_path, lockstep=True, loop_config=cfg, scenario="precarious", pace=4.0, frames_rate_hz=30.0)
    pull = ctx.socket(zmq.PULL)
    pull.setsockopt(zmq.LINGER, 0)
    pull.connect(rig["console"].frames_address)
    got: list[dict] = []

    def frames_with_everything() -> bool:
        while pull.poll(0):
            got.append(msgpack.unpackb(pull.recv(), raw=False, strict_map_key=False))
        return (any(m["type"] == "frame" and "belief" in m and "concern" in m and m.get("gaze") for m in got)
                and any(m["type"] == "frame" and m.get("fixation") for m in got))

    try:
        wait_for(frames_with_everything, "a frame with belief, concern and gaze, and one with the ongoing fixation")
    finally:
        rig["finish"]()
        pull.close(linger=0)
    goals = list(rig["loop"].goal_names)
    hello = next(m for m in got if m["type"] == "hello")
    assert hello["goals"] == goals and hello["obstacles"] == ["obstacle"]
    f = next(m for m in got if m["type"] == "frame" and "belief" in m and "concern" in m and m.get("gaze"))
    assert set(f["belief"]) == set(goals) and abs(sum(f["belief"].values()) - 1) < 1e-9
    assert set(f["concern"]) == {"obstacle"} and f["concern"]["obstacle"]["beta"] > 0
    assert f["joystick"]["mode"] in (0, 1, 2) and "steps" in f["health"] and "twist_reasons" in f["health"]
    # the ongoing fixation (issue 19): its start, dwell so far, mean position and provisional label
    o = next(m["fixation"] for m in got if m["type"] == "frame" and m.get("fixation"))
    assert o["dwell_s"] >= 0.05 and o["start_s"] <= next(m["t_s"] for m in got if m.get("fixation") is o)
    assert o["label"] in set(rig["loop"].keypoint_names) | {"none"} and o["x_px"] is not None
