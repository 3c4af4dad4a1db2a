"""``gazeassist live`` and ``gazeassist bench live``: live streams (live/)."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
from pathlib import Path
from typing import Optional

import typer
from rich.progress import Progress
from rich.table import Table

from gazeassist.base.errors import GazeassistError
from gazeassist.cli._app import DETECT_METHODS, app, bench_app, choice_option, console, err_console, file_option, ranged_option


def _static_keypoints_from_file(path: Path) -> dict[str, tuple[float, float]]:
    """Median pixel position per keypoint name of a canonical keypoints file."""
    import numpy as np

    from gazeassist.io.canonical import read_keypoints

    kp = read_keypoints(path)
    out = {}
    for name in kp.names:
        _, xy = kp.track(name)
        out[name] = (float(np.median(xy[:, 0])), float(np.median(xy[:, 1])))
    return out


#: Fault counters of :meth:`LiveSession.status` and their labels on the status line, shown
#: only when non-zero (a healthy session's line stays short).
STATUS_FAULTS = (
    ("duplicates", "dup"),
    ("out_of_order", "ooo"),
    ("malformed", "bad"),
    ("clock_resets", "clock resets"),
    ("stage_errors", "stage errors"),
    ("callback_errors", "callback errors"),
    ("log_write_errors", "log write errors"),
    ("log_pending", "log pending"),
    ("log_dropped", "log dropped"),
)


def format_faults(d: dict, keys=None) -> str:
    """The non-zero fault counters of a status dict, e.g. ``"dup 2 log write errors 5"``
    (``""`` when there are none); ``keys`` limits them to those status keys."""
    return " ".join(f"{label} {d[k]}" for k, label in STATUS_FAULTS if d.get(k) and (keys is None or k in keys))


def format_status(d: dict, n_fixations: int) -> str:
    """One status line from :meth:`LiveSession.status` (faults right after the sample
    counts, so that a line clipped to the terminal width still shows them)."""
    state = "STALE" if d["stale"] else "fresh"
    conn = "connected" if d["connected"] else "reconnecting"
    age = "" if not math.isfinite(d["age_ms"]) else f" age {d['age_ms']:.1f} ms"
    faults = format_faults(d)
    return (
        f"{conn} {state} | samples {d['received']} ok {d['ok']}" + (f" | {faults}" if faults else "")
        + f" | fixations {n_fixations} | reconnects {max(0, d['connects'] - 1)}{age}"
    )


def _neon_address(neon: str) -> tuple[str, int]:
    """``HOST[:PORT]`` of a Neon companion (port 8080 when not given) as (host, port)."""
    host, _, port = neon.partition(":")
    try:
        return host, int(port) if port else 8080
    except ValueError:
        raise GazeassistError(f"bad Neon address {neon!r}: HOST[:PORT]", column="neon") from None


@app.command("live")
def live_command(
    pupil: str = typer.Option("127.0.0.1:50020", "--pupil", help="Pupil Remote address HOST:PORT of Pupil Capture."),
    log: Path = typer.Option(..., "-o", "--out", "--log", help="Folder for the append-only logs (samples.csv, outputs.jsonl, events.jsonl)."),
    camera: Optional[Path] = typer.Option(None, "--camera", help="World camera file (JSON, world.intrinsics); default Pupil Core 1280x720."),
    method: str = choice_option("ibmm", "--method", choices=DETECT_METHODS, help="Fixation detector, fitted on the first --calibration-s of live gaze (ibmm, the default as in detect/demo/study: its velocity threshold is learned there; if that gaze cannot be fitted on, e.g. the eye was lost, a calibration_retry record is logged and it fits again after another --calibration-s)."),
    calibration_s: Optional[float] = typer.Option(None, "--calibration-s", help="Seconds of live gaze the detector is fitted on before streaming (default 2; with --robot the loop's, 1.5)."),
    keypoints: Optional[Path] = typer.Option(None, "--keypoints", help="Canonical keypoints file; median positions become static targets for the streaming labeler."),
    duration_s: Optional[float] = ranged_option(None, "--duration-s", lo=0.0, lo_open=True, help="Stop after this many seconds (default: until Ctrl-C)."),
    connect_timeout_s: float = ranged_option(10.0, "--connect-timeout-s", lo=0.0, help="An address that has not answered once within this many seconds is an error (exit 2) naming it; 0 = keep trying."),
    pupil_topics: bool = typer.Option(False, "--pupil-data", help="Also subscribe to pupil.* (logged with the rest)."),
    stale_after_s: float = typer.Option(0.25, "--stale-after-s", help="No usable gaze this long marks gaze stale, seconds."),
    reconnect_after_s: float = typer.Option(1.0, "--reconnect-after-s", help="No message this long triggers a reconnect, seconds."),
    reorder_window_s: float = typer.Option(0.0, "--reorder-window-s", help="Hold samples this long to put late ones back in order (adds latency), seconds."),
    loopback: bool = typer.Option(False, "--loopback", help="Start a simulated Pupil Capture on 127.0.0.1 and connect to it (no hardware needed)."),
    joystick: Optional[Path] = typer.Option(None, "--joystick", help="Linux joystick device (e.g. /dev/input/js0); logged to joystick.csv, button 0 cycles the mode."),
    neon: Optional[str] = typer.Option(None, "--neon", help="Stream from a Neon Companion device HOST[:PORT] instead (needs the optional pupil-labs-realtime-api)."),
    log_backlog_mb: float = typer.Option(4.0, "--log-backlog-mb", help="While log writes fail (disk full), hold at most this much per file in memory, MiB; lines beyond are dropped and counted."),
    console_on: bool = typer.Option(False, "--console", help="Also serve the operator console (a web page of gaze, fixations, labels and health) from a child process; the URL is printed. The loop only hands it frames without waiting (dropped frames are counted); the logs never depend on it."),
    console_port: int = typer.Option(8765, "--console-port", help="--console: port of the page (0: a free one)."),
    console_host: str = typer.Option("127.0.0.1", "--console-host", help="--console: interface of the page (127.0.0.1 by default; another host gets a token in the URL)."),
    console_rate_hz: float = typer.Option(30.0, "--console-rate-hz", help="--console: most frames per second sent to the page, Hz."),
    world_frames: bool = typer.Option(False, "--world-frames", help="Also subscribe to frame.* (Pupil Capture's Frame Publisher plugin, format JPEG): --console shows the newest world-camera image behind the live scene (at most 10 a second; schematic image plane without it). World frames are counted (world_frames), not logged. With --loopback the simulated tracker streams synthetic world frames at 10 Hz. With --robot, --layout and --scene: the tag tracker on these frames gives the camera pose and the keypoints."),
    robot: Optional[str] = typer.Option(None, "--robot", help="Run the assistance loop and command this robot link (registered names; shipped: sim, the in-process simulated eating world at wall-clock pace; ros when the ROS bridge is installed). Each control step's belief (p_<goal>), concern, beta, safety status and sent twist (twist_vx .. twist_wz) go to outputs.jsonl. Without --robot: the streaming pipeline only, as before."),
    goals: Optional[Path] = typer.Option(None, "--goals", help="--robot: goals.json (goal poses in the robot base frame); default: the simulated scenario's."),
    scenario: Optional[str] = typer.Option(None, "--scenario", help="--robot sim: shipped scenario name or TOML path (default: default)."),
    user: int = typer.Option(0, "--user", help="--robot sim: simulated user number (drawn from the population with --seed, as in simulate)."),
    seed: int = typer.Option(0, "--seed", help="--robot sim: seed of the population and the trial."),
    pace: float = typer.Option(1.0, "--pace", help="--robot sim: simulated seconds per wall second (1 = real time)."),
    command_timeout_s: float = ranged_option(0.5, "--command-timeout-s", lo=0.0, lo_open=True, help="--robot sim: wall seconds the simulated (or replayed) arm waits at each control step for the loop's twist before it moves on with a zero twist (a missed command, counted). The wait starts once the loop has asked for a first state. Raise it for deterministic replays on a loaded machine."),
    replay: Optional[Path] = typer.Option(None, "--replay", help="--robot sim --loopback: replay this trial folder's logs (robot, joystick, keypoints; its gaze through the loopback tracker) instead of simulating a user."),
    condition: Optional[str] = typer.Option(None, "--condition", help="--robot: the loop as one of the goal study's conditions (joystick, gaze, joystick+gaze, policy-blend); default: the loop's defaults (fused belief, hindsight assistance scaled by confidence, no assistance while the stick is at rest)."),
    loop_config: Optional[Path] = typer.Option(None, "--loop-config", help="--robot: a TOML file with a [loop] table (gazeassist.loop.LoopConfig; its [loop.safety] names a safety-limits TOML)."),
    fits: str = choice_option("background", "--fits", choices=("background", "thread", "inline"), help="--robot: where the detector calibration and labeler refits run (background: a worker process, the control step never waits; inline: in the step, deterministic, for replays and tests)."),
    joystick_timeout_s: float = typer.Option(0.2, "--joystick-timeout-s", help="--robot: deadman: the joystick source lost or silent (no input and no liveness) this long gives a zero twist, seconds."),
    layout: Optional[Path] = typer.Option(None, "--layout", help="--robot --world-frames: tag layout TOML (tags.toml) for the tag tracker."),
    scene_file: Optional[Path] = typer.Option(None, "--scene", help="--robot --world-frames: scene objects TOML (scene.toml: goal and obstacle points in the base frame), projected through the tracked camera pose."),
    console_keys: bool = typer.Option(False, "--console-keys", help="--robot --console: the page's keys drive (arrows/WASD, M cycles the mode); the page sends a 30 Hz heartbeat while a key is held, and silence beyond --joystick-timeout-s with the stick deflected trips the deadman."),
    # --robot ros (gazeassist.ros.link): the ROS 1 bridge's options, passed to its factory
    robot_type: str = typer.Option("m1n6s200", "--robot-type", help="--robot ros: kinova-ros robot type (topics /<robot_type>_driver/...; m1n6s200 Mico, j2n6s300 JACO2)."),
    ros_output: str = choice_option("kinova", "--ros-output", choices=("kinova", "twist"), help="--robot ros (not --output: that spelling is reserved for main outputs): kinova (kinova_msgs/PoseVelocity at 100 Hz) or twist (geometry_msgs/TwistStamped, MoveIt Servo style, 30 Hz)."),
    joy_topic: str = typer.Option("/ada/joy", "--joy-topic", help="--robot ros: the sensor_msgs/Joy topic of the stick (ada conventions; joy_node needs autorepeat_rate)."),
    bag: Optional[Path] = typer.Option(None, "--bag", help="--robot ros: write the session's inputs and outputs as a ROS 1 bag (gazeassist convert BAG reads it)."),
) -> None:
    """Run the streaming pipeline on a live Pupil Capture gaze stream, logging everything.

    With --robot, run the assistance loop: gaze (the tracker), joystick, robot state and
    keypoints in; per control step the safe twist to the robot and one line in
    outputs.jsonl. `gazeassist live --loopback --robot sim -o DIR` runs a whole assisted
    trial of a simulated user at wall-clock pace through the loopback tracker's sockets and
    also saves the trial folder in DIR (score, infer and console read it). Emergency stop:
    the console page's Escape key or SIGUSR1 (SIGUSR2 releases it); both are logged.
    """
    if robot is not None:
        return _live_assisted(
            robot=robot, pupil=pupil, out=log, camera=camera, keypoints=keypoints, duration_s=duration_s, stale_after_s=stale_after_s,
            reconnect_after_s=reconnect_after_s, loopback=loopback, joystick=joystick, neon=neon, log_backlog_mb=log_backlog_mb,
            console_on=console_on, console_port=console_port, console_host=console_host, console_rate_hz=console_rate_hz,
            world_frames=world_frames, goals=goals, scenario=scenario, user=user, seed=seed, pace=pace, replay=replay,
            command_timeout_s=command_timeout_s,
            condition=condition, loop_config=loop_config, fits=fits, joystick_timeout_s=joystick_timeout_s, layout=layout,
            scene_file=scene_file, console_keys=console_keys, method=method, calibration_s=calibration_s,
            robot_options={"robot_type": robot_type, "output": ros_output, "joy_topic": joy_topic, "bag": bag})
    for flag, v in (("--goals", goals), ("--scenario", scenario), ("--replay", replay), ("--condition", condition), ("--bag", bag),
                    ("--loop-config", loop_config), ("--layout", layout), ("--scene", scene_file)):
        if v is not None:
            raise GazeassistError(f"{flag} needs --robot", column=flag)
    if console_keys:
        raise GazeassistError("--console-keys needs --robot", column="--console-keys")
    if calibration_s is None:
        calibration_s = 2.0
    from gazeassist.io.camera_files import load_camera
    from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA
    from gazeassist.live import DetectorStage, GazeStateStage, LabelerStage, LiveLog, LiveSession, LoopbackPupilServer, Pipeline, PupilRemote, parse_address, static_keypoints

    server = None
    if not (math.isfinite(log_backlog_mb) and log_backlog_mb > 0):
        raise GazeassistError(f"--log-backlog-mb must be positive, got {log_backlog_mb!r}", column="log_backlog_mb")
    if neon is not None and loopback:
        raise GazeassistError("use either --neon or --loopback, not both", column="neon")
    if console_on and not (math.isfinite(console_rate_hz) and console_rate_hz > 0):
        raise GazeassistError(f"--console-rate-hz must be positive, got {console_rate_hz!r}", column="console_rate_hz")
    if console_on and not 0 <= console_port < 65536:
        raise GazeassistError(f"--console-port must be 0..65535, got {console_port}", column="console_port")
    if camera is not None:
        cam = load_camera(camera)
    elif neon is not None:
        from gazeassist.base.camera import CameraModel

        # Neon's nominal scene camera (1600x1200, f ~ 886 px); pass --camera scene_camera.json for the real one.
        cam = CameraModel.pinhole(1600, 1200, 886.0)
        err_console.print("[yellow]warning:[/yellow] no --camera: assuming Neon's nominal 1600x1200 pinhole camera", highlight=False)
    else:
        cam = PUPIL_CORE_DEFAULT_CAMERA
    if neon is not None:
        from gazeassist.live.sources.neon import NeonBridge

        server = NeonBridge(*_neon_address(neon)).start()
        host, port = "127.0.0.1", server.remote_port
        err_console.print(f"Neon {neon} bridged to a local Pupil Remote on 127.0.0.1:{port}")
    elif loopback:
        server = LoopbackPupilServer(rate_hz=200.0, world_hz=10.0 if world_frames else None, world_size=cam.resolution).start()
        host, port = "127.0.0.1", server.remote_port
        err_console.print(f"loopback Pupil Capture on 127.0.0.1:{port}")
    else:
        host, port = parse_address(pupil)
    stages = [GazeStateStage(), DetectorStage(cam, method=method, calibration_s=calibration_s)]
    if keypoints is not None:
        from gazeassist.labeling import StreamingLabeler

        targets = _static_keypoints_from_file(keypoints)
        stages.append(LabelerStage(StreamingLabeler(cam, list(targets)), static_keypoints(targets)))
    topics = ("gaze.", "pupil.") if pupil_topics else ("gaze.",)
    if world_frames:
        topics += ("frame.",)
    js = None
    if joystick is not None:
        from gazeassist.live.sources.joystick import LinuxJoystick

        if not joystick.exists():
            raise GazeassistError("joystick device not found", file=joystick)
        js = LinuxJoystick(joystick).start()
    session = LiveSession(
        PupilRemote(host, port), Pipeline(stages), LiveLog(log, max_pending_bytes=max(1, int(log_backlog_mb * 1024 * 1024))), resolution=cam.resolution, topics=topics,
        stale_after_s=stale_after_s, reconnect_after_s=reconnect_after_s, reorder_window_s=reorder_window_s, joystick=js,
    )
    feed = child = tap = None
    if console_on:
        from gazeassist.live.console.child import ConsoleChild
        from gazeassist.live.console.feed import ConsoleFeed
        from gazeassist.live.console.tap import ConsoleTap

        feed = ConsoleFeed("127.0.0.1")
        source = "neon" if neon is not None else "loopback" if loopback else "pupil"
        tap = ConsoleTap(feed, session, rate_hz=console_rate_hz, source=source,
                         keypoints=targets if keypoints is not None else None)
        child = ConsoleChild(feed.frames_address, feed.inputs_address, host=console_host, port=console_port, log_path=log / "console.log")
        try:
            child.start()
        except GazeassistError:
            feed.close()
            session.close()
            if server is not None:
                server.stop()
            raise
        err_console.print(f"operator console: [bold]{child.url}[/bold]", highlight=False)
    stop = threading.Event()
    never_connected = threading.Event()
    if connect_timeout_s > 0 and not loopback:
        # an address nothing answers on (a typo, a wrong port) must not run silently to "0 connects";
        # --loopback is our own server in this process: no address a user could have mistyped
        def _give_up() -> None:
            if session.stats.connects == 0:
                never_connected.set()
                stop.set()

        watchdog = threading.Timer(connect_timeout_s, _give_up)
        watchdog.daemon = True
        watchdog.start()
    try:
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
    except ValueError:  # not the main thread (e.g. called from a test runner thread)
        pass
    tty = err_console.is_terminal

    def status(d: dict) -> None:
        line = format_status(d, stages[1].n_fixations)
        if tty:
            # One terminal row, overwritten in place: a wrapped line would not be.
            width = max(20, err_console.width - 1)
            err_console.print(line[:width].ljust(min(110, width)), end="\r", highlight=False)
        else:
            err_console.print(line, highlight=False)

    try:
        stats = session.run(duration_s=duration_s, stop=stop, status=status, status_interval_s=0.5 if tty else 5.0,
                            on_step=tap.tick if tap is not None else None)
    except KeyboardInterrupt:
        session.close()
        stats = session.stats
    finally:
        if child is not None:
            child.stop()
        if feed is not None:
            feed.close()
        if server is not None:
            server.stop()
        if js is not None:
            js.stop()
    if tty:
        err_console.print()
    if never_connected.is_set():
        where = f"--neon {neon}" if neon is not None else f"--pupil {pupil}"
        raise GazeassistError(f"{where}: nothing answered at {host}:{port} within {connect_timeout_s:g} s "
                              "(is Pupil Capture running there with Pupil Remote on that port? --connect-timeout-s waits longer); "
                              f"logs in {log}")
    console.print(
        f"received {stats.received} samples ({stats.ok} in order, {stats.duplicates} duplicates, {stats.out_of_order} out of order), "
        f"{stats.malformed} malformed, {stats.joystick} joystick states, {stats.outputs} outputs, {stats.connects} connects; logs in {log}"
    )
    if world_frames:
        console.print(f"world frames: {stats.world_frames} received" + (f", {stats.other_frames} other frame.* messages ignored" if stats.other_frames else ""), highlight=False)
    end = session.status()
    faults = format_faults(end, keys=("clock_resets", "stage_errors", "callback_errors", "log_write_errors", "log_dropped"))
    if end["log_pending"]:
        # The last flush on close failed too: these lines die with the process.
        faults += f"{' ' if faults else ''}log lines never written {end['log_pending']}"
    if faults:
        console.print(f"faults: {faults} (details in {log / 'events.jsonl'})", highlight=False)
    if tap is not None:
        fr = tap.frames
        console.print(f"console: {fr.n_frames - fr.n_frames_dropped} frames sent, {fr.n_frames_dropped} dropped "
                      f"({fr.n_samples_dropped} of {fr.n_samples} samples not shown; all are logged)"
                      + (f"; world images {fr.n_world_sent} sent of {fr.n_world_received} received (the newest, at most 10/s)" if world_frames else ""),
                      highlight=False)


def _loop_config(*, condition, loop_config, fits, joystick_timeout_s, tracker_clock, method, calibration_s, control_hz=None):
    """The loop's composition for ``live --robot``: a preset or TOML, then the live settings."""
    from dataclasses import replace

    from gazeassist.loop import LoopConfig, SafetyLimits

    if condition is not None and loop_config is not None:
        raise GazeassistError("use either --condition or --loop-config, not both", column="condition")
    if condition is not None:
        from gazeassist.study.goal_policies import GOAL_CONDITIONS, goal_condition_config

        if condition not in GOAL_CONDITIONS:
            raise GazeassistError(f"unknown --condition '{condition}' (known: {', '.join(GOAL_CONDITIONS)})", column="condition")
        cfg = goal_condition_config(condition)
    elif loop_config is not None:
        cfg = LoopConfig.from_toml(loop_config)
    else:
        cfg = LoopConfig()
    limits = cfg.safety if cfg.safety is not None else SafetyLimits.load()
    over = {"fits": fits, "tracker_clock": tracker_clock, "detector": method,
            "safety": replace(limits, joystick_timeout_s=float(joystick_timeout_s))}
    if calibration_s is not None:
        over["calibration_s"] = float(calibration_s)
    if control_hz is not None:
        over["control_hz"] = float(control_hz)
    return replace(cfg, **over)


def _live_assisted(*, robot, pupil, out, camera, keypoints, duration_s, stale_after_s, reconnect_after_s, loopback, joystick, neon,
                   log_backlog_mb, console_on, console_port, console_host, console_rate_hz, world_frames, goals, scenario, user, seed,
                   pace, replay, condition, loop_config, fits, joystick_timeout_s, layout, scene_file, console_keys, method,
                   calibration_s, command_timeout_s=0.5, robot_options=None) -> None:
    """``gazeassist live --robot ...``: adapters -> AssistLoop -> robot link, every step logged (live/runtime/runner)."""
    from dataclasses import replace

    from gazeassist.io.camera_files import load_camera
    from gazeassist.live import LiveLog, LiveSession, LoopbackPupilServer, Pipeline, PupilRemote, parse_address
    from gazeassist.live.runtime.pipeline import GazeStateStage
    from gazeassist.live.runtime.robots import RobotContext, make_robot
    from gazeassist.live.runtime.runner import LiveRunner
    from gazeassist.live.sources.gaze import LoopbackGazeFeed, SessionGazeSource
    from gazeassist.loop import AssistLoop

    if not (math.isfinite(joystick_timeout_s) and joystick_timeout_s > 0):
        raise GazeassistError(f"--joystick-timeout-s must be positive, got {joystick_timeout_s!r}", column="joystick_timeout_s")
    if not (math.isfinite(pace) and pace > 0):
        raise GazeassistError(f"--pace must be positive, got {pace!r}", column="pace")
    if not (math.isfinite(log_backlog_mb) and log_backlog_mb > 0):
        raise GazeassistError(f"--log-backlog-mb must be positive, got {log_backlog_mb!r}", column="log_backlog_mb")
    if neon is not None and loopback:
        raise GazeassistError("use either --neon or --loopback, not both", column="neon")
    if replay is not None and not loopback:
        raise GazeassistError("--replay needs --loopback (the trial's gaze is served by the loopback tracker)", column="replay")
    if replay is not None and not (Path(replay) / "trial.json").exists():
        raise GazeassistError("not a trial folder (no trial.json)", file=Path(replay) / "trial.json")
    if (layout is None) != (scene_file is None):
        raise GazeassistError("the tag tracker needs both --layout and --scene", column="layout")
    if layout is not None and not world_frames:
        raise GazeassistError("--layout/--scene need --world-frames (the tag tracker runs on the world frames)", column="layout")
    if console_keys and not console_on:
        raise GazeassistError("--console-keys needs --console", column="console_keys")
    if joystick is not None and not joystick.exists():
        raise GazeassistError("joystick device not found", file=joystick)
    # the loop's composition first: a bad --condition or --loop-config costs nothing
    cfg = _loop_config(condition=condition, loop_config=loop_config, fits=fits, joystick_timeout_s=joystick_timeout_s,
                       tracker_clock="offset", method=method, calibration_s=calibration_s)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    simulated_gaze = loopback and robot == "sim"  # the simulated user's (or the replayed trial's) gaze on the loopback tracker
    server = feed = None
    if simulated_gaze:
        server = LoopbackPupilServer(rate_hz=None)
        feed = LoopbackGazeFeed(server, (1, 1))  # resolution set below, before anything is published
    options = {"scenario": scenario, "user": user, "seed": seed, "pace": pace, "replay": replay, "joystick_timeout_s": joystick_timeout_s,
               "command_timeout_s": command_timeout_s,
               "goals": goals, "camera": camera, **(robot_options or {})}
    setup = make_robot(robot, RobotContext(options=options, gaze_out=feed.publish if feed is not None else None))
    link = setup.link
    cam = load_camera(camera) if camera is not None else setup.camera
    if cam is None:
        from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA

        cam = PUPIL_CORE_DEFAULT_CAMERA
    if feed is not None:
        feed.w, feed.h = float(cam.resolution[0]), float(cam.resolution[1])
    if goals is not None:
        from gazeassist.io.goals import read_goals

        goal_set = read_goals(goals)
    else:
        goal_set = setup.goals
    if goal_set is None:
        raise GazeassistError(f"--robot {robot} knows no goals: give --goals goals.json", column="goals")
    # ---- the scene source: tag tracker > keypoints file > the robot's (simulator's) own
    scene = None
    if layout is not None:
        from gazeassist.live.sources.scene import TagScene
        from gazeassist.scene.layout import read_scene_objects, read_tag_layout

        scene = TagScene(goal_set, cam, read_tag_layout(layout), read_scene_objects(scene_file), obstacles=setup.obstacles).start()
    elif keypoints is not None:
        from gazeassist.live.sources.scene import StaticScene

        scene = StaticScene(goal_set, cam, _static_keypoints_from_file(keypoints), obstacles=setup.obstacles)
    elif setup.scene is not None:
        scene = setup.scene
    if scene is None:
        raise GazeassistError(f"--robot {robot}: no keypoints for labeling: give --keypoints FILE or --world-frames --layout --scene",
                              column="keypoints")
    # ---- the tracker: a live session (logs samples.csv, survives disconnects and clock resets)
    if neon is not None:
        from gazeassist.live.sources.neon import NeonBridge

        server = NeonBridge(*_neon_address(neon))
    elif loopback and server is None:
        server = LoopbackPupilServer(rate_hz=200.0, world_hz=10.0 if world_frames else None, world_size=cam.resolution)
    if server is not None:
        server.start()
        host, port = "127.0.0.1", server.remote_port
        err_console.print(f"{'Neon ' + neon + ' bridged to a local' if neon else 'loopback'} Pupil Remote on 127.0.0.1:{port}", highlight=False)
    else:
        host, port = parse_address(pupil)
    collect = SessionGazeSource.stage()
    topics = ("gaze.", "frame.") if world_frames else ("gaze.",)
    if feed is not None:
        from gazeassist.live.runtime.session import SYNC_TOPIC

        topics += (SYNC_TOPIC,)
    live_log = LiveLog(out, max_pending_bytes=max(1, int(log_backlog_mb * 1024 * 1024)))
    session = LiveSession(PupilRemote(host, port), Pipeline([GazeStateStage(), collect]), live_log, resolution=cam.resolution,
                          topics=topics, stale_after_s=stale_after_s, reconnect_after_s=reconnect_after_s,
                          on_world_frame=scene.on_world_frame if hasattr(scene, "on_world_frame") else None)
    gaze_src = SessionGazeSource(session, collect)
    lockstep = bool(getattr(link, "lockstep", False))
    # a simulated tracker and a lockstep simulated robot share the simulator's clock
    cfg = replace(cfg, tracker_clock="shared" if (simulated_gaze and lockstep) else "offset")
    names = scene.keypoint_names()
    loop = AssistLoop(goal_set, cam, names, cfg, obstacles=scene.obstacles())
    # ---- the joystick: a device > the console's keys > the robot's (the simulated user's stick)
    js = None
    if joystick is not None:
        from gazeassist.live.sources.joystick import LinuxJoystick
        from gazeassist.live.sources.joysticks import LinuxJoystickSource

        js = LinuxJoystickSource(LinuxJoystick(joystick).start(), log=live_log)
    elif console_keys:
        from gazeassist.live.sources.joysticks import ConsoleKeysSource

        js = ConsoleKeysSource(timeout_s=joystick_timeout_s)
    else:
        js = setup.joystick
    cfeed = child = frames = None
    if console_on:
        from gazeassist.live.console.child import ConsoleChild
        from gazeassist.live.console.feed import ConsoleFeed
        from gazeassist.live.console.tap import ConsoleFrames

        cfeed = ConsoleFeed("127.0.0.1")
        hello = {"source": "sim" if robot == "sim" and loopback else "loopback" if loopback else "neon" if neon else "pupil",
                 "resolution": list(cam.resolution), "keypoints": list(names), "goals": list(goal_set.names),
                 "obstacles": [getattr(b, "name", str(b)) for b in scene.obstacles()], "modes": 3, "drivable": bool(console_keys),
                 "robot": robot, "estop_key": "Escape"}
        frames = ConsoleFrames(cfeed, hello, rate_hz=console_rate_hz)
        child = ConsoleChild(cfeed.frames_address, cfeed.inputs_address, host=console_host, port=console_port, log_path=out / "console.log")
        child.start()
        err_console.print(f"operator console: [bold]{child.url}[/bold] (Escape: emergency stop)", highlight=False)
    barrier = (lambda: gaze_src.caught_up(feed.n_published)) if (feed is not None and lockstep) else None
    runner = LiveRunner(loop, link, gaze=gaze_src, joystick=js, scene=scene, log=live_log, frames=frames, console_feed=cfeed,
                        gaze_barrier=barrier, state_timeout_s=max(0.1, 10.0 / cfg.control_hz / pace))
    stop = threading.Event()
    for sig, fn in ((signal.SIGTERM, lambda *_: stop.set()), (signal.SIGUSR1, lambda *_: runner.estop("signal")),
                    (signal.SIGUSR2, lambda *_: runner.reset_estop("signal"))):
        try:
            signal.signal(sig, fn)
        except ValueError:  # not the main thread (a test runner's)
            pass
    live_log.event("live_started", robot=robot, lockstep=lockstep, tracker_clock=cfg.tracker_clock, fits=cfg.fits,
                   goals=list(goal_set.names), keypoints=list(names), pid=os.getpid(), **setup.info)
    err_console.print(f"assistance loop on --robot {robot} ({'lockstep with the simulated clock' if lockstep else f'{cfg.control_hz:g} Hz wall clock'}), "
                      f"{len(goal_set)} goals; emergency stop: kill -USR1 {os.getpid()}", highlight=False)
    try:
        if feed is not None and not gaze_src.wait_subscribed(feed.send_marker):
            raise GazeassistError("the loopback tracker's gaze subscription did not come up within 10 s", column="loopback")
        if hasattr(link, "start"):
            link.start()
        try:
            stats = runner.run(duration_s=duration_s, stop=stop)
        except KeyboardInterrupt:
            stats = runner.stats
    finally:
        link.close()
        if getattr(link, "error", None) is not None:
            live_log.event("robot_error", error=f"{type(link.error).__name__}: {link.error}")
        loop.close()
        if hasattr(scene, "close"):
            scene.close()
        if js is not None and hasattr(js, "close"):
            js.close()
        if child is not None:
            child.stop()
        if cfeed is not None:
            cfeed.close()
        gaze_src.close()  # closes the session and its log
        if server is not None:
            server.stop()
    saved = None
    if setup.finish is not None:
        setup.finish(out)
        saved = out if (out / "trial.json").exists() else None
    if saved is not None and cfg.keep_log:
        from gazeassist.io.canonical import write_fixations

        # the loop's own labeled fixations (streaming detector + labeler), for `gazeassist score DIR`
        write_fixations(loop.log.labeled_fixations(names), out / "fixations_labeled.csv")
    if getattr(link, "error", None) is not None:
        raise GazeassistError(f"the simulated robot failed: {type(link.error).__name__}: {link.error}", file=out / "events.jsonl")
    sc = loop.safety_counters()
    fired = ", ".join(f"{k} {v}" for k, v in stats.reasons.items() if v)
    console.print(f"{stats.steps} control steps ({stats.gaze_samples} gaze samples, {stats.keypoint_observations} keypoint frames, "
                  f"{stats.joystick_inputs} joystick inputs); safety: {fired or 'nothing fired'}; estops {stats.estops}; "
                  f"ended: {runner.finished_reason or 'interrupted'}; outputs.jsonl in {out}", highlight=False)
    bad = {k: v for k, v in sc.items() if k.startswith("bad_") and v}
    if bad or stats.barrier_timeouts or stats.state_timeouts:
        console.print(f"faults: {bad} barrier timeouts {stats.barrier_timeouts} state timeouts {stats.state_timeouts} "
                      f"(details in {out / 'events.jsonl'})", highlight=False)
    if saved is not None:
        i = json.loads((out / "trial.json").read_text())
        console.print(f"trial folder {out}: success {i.get('success')}, duration {i.get('duration_s', float('nan')):.2f} s "
                      "(gazeassist score / infer / console read it)", highlight=False)


@bench_app.command("live")
def bench_live_command(
    rate_hz: float = typer.Option(200.0, "--rate-hz", help="Gaze rate of the loopback server, Hz."),
    seconds: float = typer.Option(6.0, "--duration-s", help="Measured seconds per variant (split over rounds)."),
    seconds_old: Optional[float] = typer.Option(None, "--seconds", hidden=True, help="Old spelling of --duration-s."),
    rounds: int = typer.Option(3, "--rounds", help="Alternating baseline/pipeline rounds."),
    method: str = choice_option("ibmm", "--method", choices=DETECT_METHODS, help="Detector in the pipeline (ibmm, as in live; its one-off calibration fit is reported apart from the per-sample latency)."),
    labeler: bool = typer.Option(True, "--labeler/--no-labeler", help="Include the streaming labeler stage."),
    server: str = typer.Option("process", "--server", help="Run the loopback Pupil server in its own 'process' (like Capture) or in a 'thread'."),
) -> None:
    """End-to-end latency publish -> pipeline updated on loopback, against raw ZMQ (p50/p99)."""
    from gazeassist.bench.live import bench_live

    if seconds_old is not None:
        seconds = seconds_old
    if server not in ("process", "thread"):
        raise GazeassistError(f"--server must be 'process' or 'thread', got {server!r}", column="server")
    if rate_hz <= 0 or seconds <= 0 or rounds < 1:
        raise GazeassistError("--rate-hz and --duration-s must be positive and --rounds at least 1", column="--rate-hz")
    with Progress(console=err_console, transient=True) as progress:
        task = progress.add_task("bench live", total=2 * rounds)
        res = bench_live(rate_hz=rate_hz, seconds=seconds, rounds=rounds, method=method, labeler=labeler, server=server, progress=lambda d, t: progress.update(task, completed=d))
    b, p = res["baseline"], res["pipeline"]
    table = Table(title=f"live latency, publish -> updated, {rate_hz:g} Hz on loopback, server in a {server} ({rounds} alternating rounds)")
    for col in ("variant", "samples", "p50 ms", "p99 ms", "max ms", "p50 / baseline", "p99 / baseline"):
        table.add_column(col, justify="right" if col != "variant" else "left")
    table.add_row("baseline: raw ZMQ SUB + msgpack", str(b["n"]), f"{b['p50_ms']:.3f}", f"{b['p99_ms']:.3f}", f"{b['max_ms']:.3f}", "1.00", "1.00")
    ratio = p["p99_ms"] / b["p99_ms"] if b["p99_ms"] > 0 else float("nan")
    ratio50 = p["p50_ms"] / b["p50_ms"] if b["p50_ms"] > 0 else float("nan")
    stages = f"log + gaze state + {res['method']}" + (" + labeler" if res["labeler"] else "")
    table.add_row(f"pipeline: {stages}", str(p["n"]), f"{p['p50_ms']:.3f}", f"{p['p99_ms']:.3f}", f"{p['max_ms']:.3f}", f"{ratio50:.2f}", f"{ratio:.2f}")
    h = res["handling"]
    table.add_row("  of which in-process: receipt -> updated", str(h["n"]), f"{h['p50_ms']:.3f}", f"{h['p99_ms']:.3f}", f"{h['max_ms']:.3f}", "", "")
    console.print(table)
    verdict = "meets" if p["p99_ms"] < 5.0 else "misses"
    console.print(
        f"pipeline p99 {p['p99_ms']:.3f} ms {verdict} the 5 ms target; detector calibration push (buffer replay, "
        f"once per session, not in the table): {res['calibration_push_ms']:.1f} ms; fixations found: {res['n_fixations']}"
    )


@bench_app.command("console")
def bench_console_command(
    rate_hz: float = typer.Option(200.0, "--rate-hz", help="Gaze rate of the loopback server, Hz."),
    seconds: float = typer.Option(16.0, "--duration-s", help="Measured seconds per variant (split over rounds)."),
    rounds: int = typer.Option(16, "--rounds", help="Rounds; each runs every variant once, in rotating order, in one live session (short rounds share the machine's load fairly)."),
    method: str = choice_option("ibmm", "--method", choices=DETECT_METHODS, help="Detector in the pipeline (as in live)."),
    labeler: bool = typer.Option(True, "--labeler/--no-labeler", help="Include the streaming labeler stage."),
    console_rate_hz: float = typer.Option(30.0, "--console-rate-hz", help="Frames per second the loop sends to the console, Hz."),
    server: str = typer.Option("process", "--server", help="Run the loopback Pupil server in its own 'process' (like Capture) or in a 'thread'."),
    niced_page: bool = typer.Option(True, "--niced-page/--no-niced-page", help="Also run the page in a second Chromium at niceness +10 (a fourth variant): what a lower-priority browser costs the loop."),
    json_out: Optional[Path] = file_option(None, "--json", example="bench_console.json", help="Also write the numbers to this JSON file."),
) -> None:
    """The console's cost to the loop (no console / console without page / with a headless-Chromium page, alternating) and publish -> page-drawn latency beside the pipeline-only latency."""
    import json
    import os

    import numpy as np

    from gazeassist.bench.console import bench_console, require_browser

    if server not in ("process", "thread"):
        raise GazeassistError(f"--server must be 'process' or 'thread', got {server!r}", column="server")
    if not (rate_hz > 0 and seconds > 0 and rounds >= 1 and console_rate_hz > 0):
        raise GazeassistError("--rate-hz, --duration-s and --console-rate-hz must be positive and --rounds at least 1", column="--rate-hz")
    require_browser()
    with Progress(console=err_console, transient=True) as progress:
        task = progress.add_task("bench console", total=(4 if niced_page else 3) * rounds)
        res = bench_console(rate_hz=rate_hz, seconds=seconds, rounds=rounds, method=method, labeler=labeler, console_rate_hz=console_rate_hz,
                            server=server, niced_page=niced_page, progress=lambda d, t: progress.update(task, completed=d))
    loop = res["loop"]
    ref, base = loop["console, no page"], loop["no console"]
    table = Table(title=f"(a) loop latency, publish -> pipeline updated, {rate_hz:g} Hz loopback, {rounds} rotating rounds, console frames at {console_rate_hz:g} Hz")
    for col in ("variant", "samples", "p50 ms", "p99 ms", "max ms", "p50 / no page", "p99 / no page", "p99 / no console"):
        table.add_column(col, justify="right" if col != "variant" else "left")
    ratio = (lambda a, b: f"{a / b:.2f}" if b and b == b and a == a else "–")
    for v in res["variants"]:
        s = loop[v]
        table.add_row(v, str(s["n"]), f"{s['p50_ms']:.3f}", f"{s['p99_ms']:.3f}", f"{s['max_ms']:.3f}", ratio(s["p50_ms"], ref["p50_ms"]),
                      ratio(s["p99_ms"], ref["p99_ms"]), ratio(s["p99_ms"], base["p99_ms"]))
    console.print(table)
    hd = res["handling"]
    console.print("in-process part (receipt -> pipeline updated) p50 / p99 ms: " + "; ".join(
        f"{v} {hd[v]['p50_ms']:.3f} / {hd[v]['p99_ms']:.3f}" for v in res["variants"]), highlight=False)
    for key, what in (("round_p99_ratio_page_vs_no_page", "page / no page"), ("round_p99_ratio_page_vs_no_console", "page / no console"),
                      ("round_p99_ratio_no_page_vs_no_console", "no page / no console"), ("round_p99_ratio_niced_page_vs_no_page", "niced page / no page"),
                      ("round_p50_ratio_page_vs_no_page", "p50 page / no page"), ("round_p50_ratio_no_page_vs_no_console", "p50 no page / no console"),
                      ("round_p50_ratio_niced_page_vs_no_page", "p50 niced page / no page")):
        r = [x for x in res.get(key, []) if x == x]
        if r:
            console.print(f"{'' if what.startswith('p50') else 'p99 '}ratio {what}, per round: min {min(r):.2f}, median {float(np.median(r)):.2f}, max {max(r):.2f} (n = {len(r)} rounds)", highlight=False)
    t2 = Table(title="(b) end to end: gaze sample published on loopback -> the page drew it (headless Chromium, drawn echoes)")
    for col in ("measure", "n", "p50 ms", "p99 ms", "max ms"):
        t2.add_column(col, justify="right" if col != "measure" else "left")
    for v, e in res["end_to_end_by_variant"].items():
        rd, p = res["receipt_to_drawn_by_variant"][v], loop[v]
        t2.add_row(f"{v}: publish -> page drew it (newest sample of a drawn frame)", str(e["n"]), f"{e['p50_ms']:.2f}", f"{e['p99_ms']:.2f}", f"{e['max_ms']:.2f}")
        t2.add_row("  of which loop receipt -> drawn", str(rd["n"]), f"{rd['p50_ms']:.2f}", f"{rd['p99_ms']:.2f}", f"{rd['max_ms']:.2f}")
        ev = res["every_sample_to_drawn_by_variant"][v]
        t2.add_row("  every sample: publish -> first drawn (waits for its frame, <= 1 / console rate)", str(ev["n"]), f"{ev['p50_ms']:.2f}", f"{ev['p99_ms']:.2f}", f"{ev['max_ms']:.2f}")
        t2.add_row("  pipeline only (publish -> updated, same rounds)", str(p["n"]), f"{p['p50_ms']:.3f}", f"{p['p99_ms']:.3f}", f"{p['max_ms']:.3f}")
    console.print(t2)
    fr = res["frames"]
    console.print(f"console frames built / dropped: " + "; ".join(f"{v}: {d['built']} / {d['dropped']}" for v, d in fr.items())
                  + f"; echoes matched {res['echoes']['matched']} of {res['echoes']['received']} received; "
                  f"console server: frames received {res['console_health'].get('frames_received')}, dropped for slow pages {res['console_health'].get('frames_dropped_slow_pages')}",
                  highlight=False)
    la = res["loadavg_1min"]
    console.print(f"machine load average (1 min) before / after: {la[0]:.2f} / {la[1]:.2f} on {os.cpu_count()} cores "
                  "(other processes compete with the loop and the page alike)", highlight=False)
    if json_out is not None:
        json_out.write_text(json.dumps(res, indent=2, default=str))
