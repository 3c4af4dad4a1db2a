"""``--robot sim``: the in-process simulated robot, or a trial's logs replayed (``--replay``).

:func:`make_sim_robot` is the registry's factory (:mod:`.robots`). Without ``replay`` it
builds a :class:`~gazeassist.sim.live_link.SimRobotLink` around simulated user
``options["user"]`` of population ``options["seed"]`` in ``options["scenario"]`` (the
``simulate`` command's derivation), whose simulated user's stick is the joystick source,
whose keypoints are the scene source, and whose gaze goes out through ``gaze_out`` (the
loopback tracker). The trial folder is saved into the output folder at the end.

With ``replay`` (a trial folder) it builds a
:class:`~gazeassist.live.sources.replay.ReplayRobotLink` over that trial's robot,
joystick, keypoint and gaze logs instead (the one-loop equality test's live path).
"""

from __future__ import annotations

from pathlib import Path

from gazeassist.live.runtime.robots import RobotContext, RobotSetup
from gazeassist.live.sources.joysticks import QueueJoystickSource
from gazeassist.live.sources.scene import QueueScene


def make_sim_robot(ctx: RobotContext) -> RobotSetup:
    o = ctx.options
    pace = float(o.get("pace", 1.0))
    timeout_s = float(o.get("joystick_timeout_s", 0.2))
    command_timeout_s = float(o.get("command_timeout_s", 0.5))
    if o.get("replay") is not None:
        from gazeassist.sim.trial import load_trial
        from gazeassist.live.sources.replay import ReplayRobotLink

        res = load_trial(Path(o["replay"]))
        names = list(res.info.get("keypoint_names") or sorted({str(n) for n in res.keypoints.name}))
        boxes = _trial_obstacles(res.info)
        scene = QueueScene(res.goals, res.camera, names)
        joystick = QueueJoystickSource(timeout_s=timeout_s)
        link = ReplayRobotLink(res.robot, res.joystick, gaze=res.gaze, keypoints=res.keypoints, gaze_out=ctx.gaze_out,
                               scene=scene, joystick=joystick, pace=pace, command_timeout_s=command_timeout_s)
        return RobotSetup(link, goals=res.goals, camera=res.camera, keypoint_names=names, obstacles=boxes,
                          joystick=joystick, scene=scene, info={"replay": str(o["replay"]), "trial_id": res.info.get("trial_id")})
    from gazeassist.sim.live_link import SimRobotLink, user_trial_config

    cfg = user_trial_config(scenario=o.get("scenario") or "default", user=int(o.get("user", 0)), seed=int(o.get("seed", 0)),
                            goal=o.get("goal"))
    joystick = QueueJoystickSource(timeout_s=timeout_s)
    link = SimRobotLink(cfg, pace=pace, gaze_out=ctx.gaze_out, joystick=joystick, command_timeout_s=command_timeout_s)
    goals, camera, names, obstacles = link.scene_facts()
    scene = QueueScene(goals, camera, names, obstacles=obstacles)
    link.scene = scene

    def finish(out) -> None:
        link.save(out)

    return RobotSetup(link, goals=goals, camera=camera, keypoint_names=names, obstacles=obstacles, joystick=joystick, scene=scene,
                      finish=finish, info={"trial_id": cfg.trial_id, "scenario": str(o.get("scenario") or "default")})


def _trial_obstacles(info: dict) -> list:
    """The obstacle boxes of a simulated trial's world (its scenario and seed); empty without one."""
    from gazeassist.base.errors import GazeassistError
    from gazeassist.sim.scenario import load_scenario
    from gazeassist.sim.world import EatingWorld

    if not info.get("obstacle_kind"):
        return []
    try:
        return EatingWorld(load_scenario(info.get("scenario", "default")), seed=int(info.get("seed", 0))).obstacle_models()
    except GazeassistError:
        return []
