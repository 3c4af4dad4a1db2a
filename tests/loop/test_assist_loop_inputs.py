"""AssistLoop's inputs and bookkeeping: keypoint observations, the tracker clock's offset and
its reset on a jump, the safety and bad-input counters, the obstacle state (the parts the
closed-loop tests in test_assist_loop.py do not reach; found by mutation testing)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gazeassist.base.camera import CameraModel
from gazeassist.base.goals import Goal, GoalSet
from gazeassist.base.obstacles import BoxObstacle
from gazeassist.loop import AssistLoop, JoystickInput, KeypointObservation, LoopConfig, ObstacleConfig, RobotState, SafetyLimits
from gazeassist.loop.safety import SAFETY_REASONS

Q = np.array([0.0, 0.0, 0.0, 1.0])
NOACC = SafetyLimits.load(max_translation_m_s2=0.0, max_rotation_rad_s2=0.0)
CAM = CameraModel.pinhole(640, 480, 500.0)
NAMES = ["g0", "g1", "g2"]


def _goals(n=3):
    return GoalSet([Goal(f"g{i}", np.array([0.1 * i - 0.1, -0.45, 0.08]), np.array([1.0, 0.0, 0.0, 0.0]), keypoint=f"g{i}")
                    for i in range(n)])


def _robot(t, p=(0.0, -0.3, 0.25)):
    return RobotState(t, np.array(p, dtype=float), Q, Q)


def test_keypoint_observations_reach_the_store_one_or_many_and_bad_rows_are_counted():
    loop = AssistLoop(_goals(), CAM, NAMES, LoopConfig(safety=NOACC))
    loop.push_keypoints(KeypointObservation(0.5, ("g0", "g1"), np.array([100.0, 200.0]), np.array([50.0, 60.0])))
    loop.push_keypoints([KeypointObservation(0.6, ("g0",), np.array([101.0]), np.array([51.0])),
                         KeypointObservation(0.7, ("g0", "g2"), np.array([102.0, 300.0]), np.array([52.0, 70.0]))])
    seen = loop.gaze.keypoints.during(0.45, 0.75, 1.0)
    np.testing.assert_array_equal(seen["g0"], [[100.0, 50.0], [101.0, 51.0], [102.0, 52.0]])
    np.testing.assert_array_equal(seen["g1"], [[200.0, 60.0]])
    np.testing.assert_array_equal(seen["g2"], [[300.0, 70.0]])
    assert loop.safety_counters()["bad_keypoints"] == 0
    # frames older than the newest of their name, and a non-finite time, are rejected and counted
    loop.push_keypoints(KeypointObservation(0.2, ("g0", "g1"), np.array([1.0, 2.0]), np.array([1.0, 2.0])))
    loop.push_keypoint_rows(np.array([np.inf]), ["g2"], np.array([5.0]), np.array([5.0]))
    assert loop.safety_counters()["bad_keypoints"] == 3
    assert len(loop.gaze.keypoints.during(0.0, 0.75, 1.0)["g0"]) == 3
    # without gaze (and no gaze concern) there is no store: keypoints are ignored
    joy = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC))
    joy.push_keypoints(KeypointObservation(0.5, ("g0",), np.array([1.0]), np.array([1.0])))
    assert joy.gaze is None and joy.safety_counters()["bad_keypoints"] == 0


def test_safety_counters_are_the_envelopes_and_the_loops_bad_inputs():
    loop = AssistLoop(_goals(), CAM, NAMES, LoopConfig(safety=NOACC))
    loop.push_robot(RobotState(0.0, np.array([np.nan, 0.0, 0.0]), Q, Q))  # dropped
    loop.push_robot(_robot(0.0))
    loop.push_joystick(JoystickInput(0.0, np.array([np.nan, 0.0]), 0))  # a stick at rest, counted
    loop.push_gaze(np.array([0.1, 0.05]), np.array([300.0, 300.0]), np.array([200.0, 200.0]), np.ones(2))  # 0.05 late
    for k in range(40):
        loop.step(0.01 * k)
    c = loop.safety_counters()
    assert set(c) == {"steps", *SAFETY_REASONS, "bad_joystick", "bad_robot", "bad_gaze", "bad_keypoints",
                      "tracker_clock_resets"}
    assert c["steps"] == 40
    assert (c["bad_robot"], c["bad_joystick"], c["bad_gaze"], c["bad_keypoints"], c["tracker_clock_resets"]) == (1, 1, 1, 0, 0)
    assert c == {**loop.safety.counters.as_dict(), "bad_joystick": 1, "bad_robot": 1, "bad_gaze": 1, "bad_keypoints": 0,
                 "tracker_clock_resets": 0}
    assert c["deadman"] == 19  # the joystick's last input at 0 s: steps after its 0.2 s timeout


def _offset_loop(**kw):
    cfg = LoopConfig(tracker_clock="offset", detector="ivt", calibration_s=0.7, fits="thread",
                     labeler_params={"calibration_fixations": 7}, safety=NOACC, **kw)
    return AssistLoop(_goals(), CAM, NAMES, cfg)


def _gaze(loop, t, received_s):
    t = np.atleast_1d(np.asarray(t, dtype=float))
    loop.push_gaze(t, np.full(len(t), 320.0), np.full(len(t), 240.0), np.ones(len(t)), received_s=received_s)


def test_tracker_clock_offset_is_the_least_delayed_sample_and_resets_on_a_jump_back():
    loop = _offset_loop()
    try:
        assert math.isnan(loop.tracker_time(0.3))  # no gaze yet: the offset is unknown
        _gaze(loop, [100.0, 100.01], received_s=0.5)
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.01 - 0.5, abs=1e-12)
        _gaze(loop, [100.02], received_s=0.4)  # less delayed: the offset grows
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.02 - 0.4, abs=1e-12)
        _gaze(loop, [100.03], received_s=0.9)  # more delayed: the offset stays
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.02 - 0.4, abs=1e-12)
        _gaze(loop, [100.04], received_s=None)  # no receipt time: no offset update
        _gaze(loop, [100.05], received_s=math.nan)
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.02 - 0.4, abs=1e-12)
        _gaze(loop, [np.nan], received_s=0.0)  # no finite sample time: nothing to learn
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.02 - 0.4, abs=1e-12)
        assert loop.counters["tracker_clock_resets"] == 0
        # a step back of less than a second is a late sample (dropped), not a new clock
        old = loop.gaze
        _gaze(loop, [99.5], received_s=1.0)
        assert loop.gaze is old and loop.counters["tracker_clock_resets"] == 0 and loop.counters["bad_gaze"] == 2
        # strong gaze evidence in the fusion, then the tracker's clock restarts at 5 s
        loop._fused.push_gaze(100.0, np.array([0.98, 0.01, 0.01]))
        assert loop._fused.update(100.1, loop.prior)[0] > 0.9
        _gaze(loop, [5.0], received_s=1.0)
        assert loop.counters["tracker_clock_resets"] == 1
        assert loop.tracker_time(1.0) == pytest.approx(5.0, abs=1e-12)  # a new offset, not the old maximum
        new = loop.gaze
        assert new is not old and new.last_sample_t_s == 5.0
        # the new streams are built as the first ones: same detector, calibration, labeler, model, worker
        assert (new.detector_name, new.calibration_s) == ("ivt", 0.7)
        assert new.labeler._hmm.calibration_fixations == 7
        assert new.gaze_model is loop.gaze_model and new.executor is loop._executor is not None
        assert new.keypoint_names == NAMES
        np.testing.assert_allclose(loop._fused.update(5.1, loop.prior), loop.prior, atol=1e-12)
    finally:
        loop.close()
    # the shared clock ignores receipt times: the offset is 0 throughout
    shared = AssistLoop(_goals(), CAM, NAMES, LoopConfig(safety=NOACC))
    shared.push_gaze(np.array([100.0]), np.array([320.0]), np.array([240.0]), np.ones(1), received_s=0.5)
    shared.push_gaze(np.array([5.0]), np.array([320.0]), np.array([240.0]), np.ones(1), received_s=1.0)
    assert shared.tracker_time(1.0) == 1.0 and shared.counters["tracker_clock_resets"] == 0


def test_obstacle_state_is_the_last_steps_tool_distance_and_clearance():
    box = BoxObstacle("cup", np.array([0.1, -0.3, 0.1]), np.array([0.04, 0.06, 0.1]))
    cfg = LoopConfig(sources=("joystick",), belief="joystick", obstacle=ObstacleConfig(concern="distance"), safety=NOACC)
    loop = AssistLoop(_goals(), None, (), cfg, obstacles=[box])
    assert loop.obstacle_state() == {"cup": {"clearance_m": math.inf, "tip_distance_m": math.inf}}  # no step yet
    loop.push_robot(_robot(0.0, (0.0, -0.31, 0.3)))
    loop.push_joystick(JoystickInput(0.0, np.zeros(2), 0))
    loop.step(0.0)
    # the tool at (0, -0.31, 0.3): outside the box by 0.08 in x, inside in y, 0.15 above its top
    d = math.hypot(0.1 - 0.02, 0.3 - 0.15)
    st = loop.obstacle_state()
    assert set(st) == {"cup"}
    assert st["cup"]["tip_distance_m"] == pytest.approx(d, abs=1e-12)
    assert st["cup"]["clearance_m"] == pytest.approx(d, abs=1e-12)  # no arm geometry: the tool point alone
    loop.push_robot(_robot(0.01, (0.1, -0.3, 0.25)))
    loop.step(0.01)
    assert loop.obstacle_state()["cup"]["tip_distance_m"] == pytest.approx(0.10, abs=1e-12)  # right above the top
    # concern "none": no obstacle term and no state, whatever the boxes
    none = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC), obstacles=[box])
    assert none.obstacle_state() == {}


def test_gaze_samples_as_objects_lists_and_scalars():
    from gazeassist.loop import GazeSample

    loop = _offset_loop()
    try:
        loop.push_gaze(GazeSample(10.0, 320.0, 240.0, 1.0), received_s=0.5)
        assert loop.gaze.last_sample_t_s == 10.0 and loop.tracker_time(1.0) == pytest.approx(10.5, abs=1e-12)
        loop.push_gaze([GazeSample(10.01, 321.0, 240.0, 1.0), GazeSample(10.02, 322.0, 241.0, 0.9)], received_s=0.5)
        assert loop.gaze.last_sample_t_s == 10.02 and loop.tracker_time(1.0) == pytest.approx(10.52, abs=1e-12)
        loop.push_gaze([], received_s=0.6)  # nothing arrived
        loop.push_gaze(10.03, 323.0, 242.0, 1.0, received_s=0.4)  # one sample as plain floats
        assert loop.gaze.last_sample_t_s == 10.03 and loop.tracker_time(1.0) == pytest.approx(1.0 + 10.03 - 0.4, abs=1e-12)
        assert loop.counters["bad_gaze"] == 0
    finally:
        loop.close()


def test_a_loop_without_a_camera_or_with_learned_concern_unfitted_is_refused():
    from gazeassist.base.errors import GazeassistError

    with pytest.raises(GazeassistError, match="need the world camera") as e:
        AssistLoop(_goals(), None, NAMES, LoopConfig())
    assert e.value.column == "camera"
    cfg = LoopConfig(sources=("joystick",), belief="joystick", obstacle=ObstacleConfig(concern="gaze"))
    with pytest.raises(GazeassistError, match="need the world camera"):  # a gaze concern needs it too
        AssistLoop(_goals(), None, NAMES, cfg)
    cfg = LoopConfig(sources=("joystick",), belief="joystick", obstacle=ObstacleConfig(concern="learned"))
    with pytest.raises(GazeassistError, match="needs a fitted LearnedConcern") as e:
        AssistLoop(_goals(), CAM, NAMES, cfg)
    assert e.value.column == "concern"


def _concern_loop(concern, **kw):
    box = BoxObstacle("cup", np.array([0.1, -0.3, 0.1]), np.array([0.04, 0.06, 0.1]))
    oc = ObstacleConfig(concern=concern, window_s=3.0, baseline_share=0.05, min_expected_s=0.25)
    cfg = LoopConfig(sources=("joystick",), belief="joystick", obstacle=oc, safety=NOACC)
    return AssistLoop(_goals(), CAM, NAMES + ["cup"], cfg, obstacles=[box], **kw)


FIXATIONS = [(0.0, 1.0, "cup"), (1.0, 2.0, "g0"), (2.0, 3.0, "cup")]


def _scores(stream, t_s=3.0, distance_m=0.5):
    for s, e, lab in FIXATIONS:
        stream.push_fixation(s, e, lab, None)
    return stream.score(t_s, distance_m)


def test_each_obstacles_concern_is_the_configured_one_on_its_own_box():
    from gazeassist.intent.concern import DistanceConcern, LearnedConcern, MaxConcern, WindowShareConcern

    window = WindowShareConcern(obstacle="cup", window_s=3.0, baseline_share=0.05, soft=False, min_expected_s=0.25)
    r_gaze = _scores(window.stream())
    assert r_gaze > 1.0  # 2 s of 3 on the cup against a 5 % baseline
    # the loop's stream per obstacle (white box: the concern of one box is not an output of its own)
    assert _scores(_concern_loop("gaze")._obs[0]["stream"]) == r_gaze
    r_dist = _scores(DistanceConcern(reference_m=0.15).stream())
    assert r_dist == -1.0 and _scores(_concern_loop("distance")._obs[0]["stream"]) == r_dist
    both = _scores(MaxConcern(window, DistanceConcern(reference_m=0.15)).stream())
    assert _scores(_concern_loop("gaze+distance")._obs[0]["stream"]) == both == r_gaze
    # a fitted learned concern (looks at the cup: concerned) is the one the loop scores with
    rng = np.random.default_rng(0)
    trials = []
    for _ in range(3):
        t, s, e, lab = 0.0, [], [], []
        while t < 40.0:
            d = rng.uniform(0.2, 0.6)
            on = (t % 20.0) > 12.0
            lab.append("cup" if rng.random() < (0.6 if on else 0.03) else "g0")
            s.append(t), e.append(t + d)
            t += d + 0.03
        from gazeassist.base.types import Fixations

        fx = Fixations(np.array(s), np.array(e), np.zeros(len(s)), np.zeros(len(s)), {"label": np.array(lab, dtype=object)})
        times = np.arange(3.0, 40.0, 0.5)
        trials.append((fx, times, (times % 20.0) > 12.0))
    learned = LearnedConcern(obstacle="cup", window_s=3.0, soft=False).fit(trials)
    loop = _concern_loop("learned", learned_concern=learned)
    assert loop.learned_concern is learned
    assert _scores(loop._obs[0]["stream"]) == _scores(learned.stream())


class _Gantry:
    """A Cartesian (x, y, z) robot carrying a rigid bar: every sample moves with the tool, so
    each point's Jacobian is the identity; the bar reaches from the tool along −y, sloping down
    0.01 m per sample, its samples 0.05 m apart in y (index 0 at the tool)."""

    def __init__(self, tool_m):
        self.tool_m = np.asarray(tool_m, dtype=float)

    def arm_samples(self):
        from gazeassist.base.obstacles import ArmSamples

        pts = self.tool_m + np.array([[0.0, -0.05 * i, -0.01 * i] for i in range(4)])
        return ArmSamples(pts, np.full(4, 0.01))

    def arm_sample_with_jacobian(self, index):
        from gazeassist.base.obstacles import ArmSamples

        s = self.arm_samples()
        jt = np.vstack([np.eye(3), np.zeros((3, 3))])
        return ArmSamples(s.points_m[index][None], s.radii_m[index:index + 1], np.eye(3)[None], jt)


def test_the_obstacle_term_pushes_the_closest_arm_point_or_the_tool_away():
    from gazeassist.assist.obstacle import obstacle_twist
    from gazeassist.base.obstacles import ArmSamples

    box = BoxObstacle("cup", np.array([0.0, -0.45, 0.1]), np.array([0.1, 0.1, 0.2]))  # top at z = 0.2
    oc = ObstacleConfig(concern="fixed", margin_m=0.04, margin_exponent=0.0)
    cfg = LoopConfig(sources=("joystick",), belief="joystick", arbitration="none", obstacle=oc, obstacle_at_rest=True,
                     safety=NOACC)
    # the tool alone, 0.02 m above the box's top (inside the 0.04 m margin): pushed up, as obstacle_twist says
    loop = AssistLoop(_goals(), None, (), cfg, obstacles=[box])
    pos = np.array([0.0, -0.45, 0.22])
    loop.push_robot(_robot(0.0, pos))
    loop.push_joystick(JoystickInput(0.0, np.zeros(2), 0))
    out = loop.step(0.0)
    o = loop._obs[0]
    want = obstacle_twist(o["cost"], ArmSamples.tip_only(pos), oc.beta0, gain_m_s=oc.gain_m_s)
    assert want[2] > 0
    np.testing.assert_array_equal(out.assisted_twist, want)
    # with an arm: the tool is far (0.1 m off the box's edge), the bar's last sample is 0.03 m above its top
    tool = np.array([0.0, -0.3, 0.26])
    arm = _Gantry(tool)
    loop = AssistLoop(_goals(), None, (), cfg, obstacles=[box], arm=arm)
    loop.push_robot(_robot(0.0, tool))
    loop.push_joystick(JoystickInput(0.0, np.zeros(2), 0))
    out = loop.step(0.0)
    clearance, k = loop._obs[0]["cost"].clearance(arm.arm_samples())
    assert k == 3 and clearance == pytest.approx(0.02, abs=1e-12)
    assert loop.obstacle_state()["cup"]["clearance_m"] == clearance
    want = obstacle_twist(loop._obs[0]["cost"], arm.arm_sample_with_jacobian(3), oc.beta0, gain_m_s=oc.gain_m_s)
    assert want[2] > 0
    np.testing.assert_array_equal(out.assisted_twist, want)
    # out of the margin: no push
    far = _Gantry(tool + [0.0, 0.0, 0.2])
    loop = AssistLoop(_goals(), None, (), cfg, obstacles=[box], arm=far)
    loop.push_robot(_robot(0.0, tool + [0.0, 0.0, 0.2]))
    loop.push_joystick(JoystickInput(0.0, np.zeros(2), 0))
    assert not loop.step(0.0).assisted_twist.any()


def test_teleoperation_gives_the_users_twist_with_no_assistance_scale():
    cfg = LoopConfig(sources=("joystick",), belief="joystick", arbitration="none", safety=NOACC)
    loop = AssistLoop(_goals(), None, (), cfg)
    for k in range(20):
        t = 0.01 * k
        loop.push_robot(_robot(t))
        loop.push_joystick(JoystickInput(t, np.array([0.5, -0.2]), 0))
        out = loop.step(t)
        assert out.safety.assistance_scale == 0.0
        np.testing.assert_array_equal(out.assisted_twist, out.user_twist)
        np.testing.assert_allclose(out.twist, out.user_twist, atol=1e-15)
    assert np.abs(out.user_twist).max() > 0
    # a stick at rest with goal assistance that may not start a motion: nothing, and scale 0
    loop = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC))
    loop.push_robot(_robot(0.0))
    loop.push_joystick(JoystickInput(0.0, np.zeros(2), 0))
    out = loop.step(0.0)
    assert out.safety.assistance_scale == 0.0 and not out.assisted_twist.any()


STICKS = [np.array(a) for a in ((0.9, -0.3), (0.2, 0.7), (-0.5, 0.1), (0.05, -0.9), (-0.7, -0.6))]


def _driven_steps(confidence, **kw):
    """A joystick loop driven 0.4 s per stick direction (:data:`STICKS`): yields, per step, the
    loop, its output and the tool position the step saw."""
    cfg = LoopConfig(sources=("joystick",), belief="joystick", confidence=confidence, yield_to_user=False, safety=NOACC, **kw)
    loop = AssistLoop(_goals(), None, (), cfg)
    pos = np.array([0.1, -0.3, 0.25])
    for k in range(40 * len(STICKS)):
        t = 0.01 * k
        pos = pos + 0.002 * np.array([STICKS[k // 40][0], STICKS[k // 40][1], 0.0])
        loop.push_robot(_robot(t, pos))
        loop.push_joystick(JoystickInput(t, STICKS[k // 40], 0))
        yield loop, loop.step(t), pos.copy()


def test_full_assistance_is_the_assistances_own_action_to_the_bit():
    """At weight 1 the twist is the arbitration's action itself, to the bit (u + 1 (a − u) would
    differ from it only by rounding, and only where a part of a is over twice u's)."""
    for loop, out, pos in _driven_steps("none"):
        u, b = out.user_twist, out.beliefs["joystick"]
        full = np.asarray(loop.assistance.action(pos, Q, u, b), dtype=float)
        assert out.safety.assistance_scale == 1.0
        np.testing.assert_array_equal(out.assisted_twist, full)


def test_a_step_at_a_non_finite_time_is_zero_with_the_prior():
    loop = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC))
    loop.push_robot(_robot(0.0))
    loop.push_joystick(JoystickInput(0.0, np.array([0.5, 0.0]), 0))
    for t in (math.nan, math.inf):
        out = loop.step(t)
        assert not out.twist.any() and not out.assisted_twist.any()
        for k in ("joystick", "gaze", "fused"):
            np.testing.assert_array_equal(out.beliefs[k], loop.prior)
        assert out.user_twist[0] != 0  # the stick is still read


# ---------------------------------------------------------------------------- mutation round 3
def test_missing_goal_keypoints_are_named_with_the_scene_keypoints():
    from gazeassist.base.errors import GazeassistError

    with pytest.raises(GazeassistError) as e:
        AssistLoop(_goals(), CAM, ["g0", "cup"], LoopConfig())
    assert str(e.value) == "column 'keypoint': goal keypoint(s) ['g1', 'g2'] are not among the scene keypoints (g0, cup)"
    # without the gaze source the goals' keypoints are not needed (a gaze concern alone)
    cfg = LoopConfig(sources=("joystick",), belief="joystick", obstacle=ObstacleConfig(concern="gaze"))
    assert AssistLoop(_goals(), CAM, ["cup"], cfg).gaze is not None


def test_malformed_robot_states_are_dropped_and_counted():
    loop = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC))
    good = _robot(0.0)
    loop.push_robot(good)
    bad = [RobotState(0.1, np.zeros(2), Q, Q),  # position of 2
           RobotState(0.1, np.zeros(3), Q[:3], Q),  # rotation of 3
           RobotState(0.1, np.zeros(3), Q, Q[:3]),  # end-effector rotation of 3
           RobotState(math.nan, np.zeros(3), Q, Q),  # no time
           RobotState(0.1, np.zeros(2), Q[:3], Q)]  # both wrong, the frame right
    for s in bad:
        loop.push_robot(s)
    assert loop.counters["bad_robot"] == len(bad) and loop._robot is good


def _trial(shift_s=0.0, clock="shared", n_steps=700, gaze_until_s=4.5):
    """The old tracker's trial through a loop with a gaze concern on one morsel (times rounded
    to 1/1024 s so that a tracker clock ``shift_s`` ahead is exact; the tracker stops at
    ``gaze_until_s``, so the gaze evidence goes stale before the end): per step the output
    and the open fixation the step saw."""
    from test_loop_equals_old_tracker import _inputs

    old, goals, camera, gaze, kp, js, rb = _inputs()
    names = [str(n) for n in old["keypoint_names"]]
    box = BoxObstacle("morsel_1", goals.by_name("morsel_1").positions_m[0], np.array([0.03, 0.03, 0.03]))
    # soft labels (the labeler's probability of the box counts) and non-default window settings
    oc = ObstacleConfig(concern="gaze", window_s=2.0, soft_labels=True, min_expected_s=0.1, baseline_share=0.1)
    cfg = LoopConfig(tracker_clock=clock, obstacle=oc, safety=NOACC)
    loop = AssistLoop(goals, camera, names, cfg, obstacles=[box])
    g = lambda t: np.round(np.asarray(t, dtype=float) * 1024.0) / 1024.0  # noqa: E731
    keep = gaze.timestamp_s < gaze_until_s
    gt = g(gaze.timestamp_s[keep])
    loop.push_gaze(gt + shift_s, gaze.x_px[keep], gaze.y_px[keep], gaze.confidence[keep], received_s=float(gt[-1]))
    loop.push_keypoint_rows(g(kp.timestamp_s) + shift_s, kp.name, kp.x_px, kp.y_px)
    steps = []
    for k in range(n_steps):
        t = float(g(rb.timestamp_s[k]))
        loop.push_joystick(JoystickInput(t, np.array([js.axis_0[k], js.axis_1[k]]), int(js.mode[k])))
        loop.push_robot(RobotState(t, rb.ee_pos_m[k], rb.ee_quat_xyzw[k], rb.ee_quat_xyzw[k]))
        out = loop.step(t)
        steps.append((t, out, loop.gaze.open_fixation(), loop.obstacle_state()["morsel_1"]["tip_distance_m"]))
    return loop, steps


@pytest.fixture(scope="module")
def shared_trial():
    return _trial()


def test_the_gaze_concern_is_the_window_stream_of_the_closed_and_the_open_fixations(shared_trial):
    from gazeassist.intent.concern import WindowShareConcern

    loop, steps = shared_trial
    oc = loop.config.obstacle
    ref = WindowShareConcern(obstacle="morsel_1", window_s=oc.window_s, baseline_share=oc.baseline_share,
                             soft=oc.soft_labels, min_expected_s=oc.min_expected_s).stream()
    n_open_on_box = 0
    for t, out, o, tip_d in steps:
        for f in out.fixations:
            ref.push_fixation(f["start_s"], f["end_s"], f["label"], f["p"].get("morsel_1"))
        if o is None:
            ref.set_open()
        else:
            ref.set_open(o["start_s"], o["end_s"], o["label"], o["p"].get("morsel_1"))
            n_open_on_box += o["label"] == "morsel_1"
        assert out.concern["morsel_1"] == ref.score(t, tip_d)
    assert n_open_on_box > 20 and max(out.concern["morsel_1"] for _, out, _, _ in steps) > 0.5
    # the log keeps the labeled fixations without the gaze stream's belief, as the outputs do
    logged = loop.log.fixations
    assert len(logged) > 3 and logged == [f for _, out, _, _ in steps for f in out.fixations]
    assert all(set(f) == {"start_s", "end_s", "x_px", "y_px", "label", "p"} for f in logged)
    assert all(out.goal_names == loop.goal_names == tuple(loop.goals.names) for _, out, _, _ in steps)


def test_a_tracker_clock_ahead_by_a_learned_offset_gives_the_shared_clocks_beliefs_and_concern(shared_trial):
    _, shared = shared_trial
    loop, ahead = _trial(shift_s=1024.0, clock="offset")
    assert loop.tracker_time(0.0) == 1024.0
    for (t, a, _, _), (_, b, _, _) in zip(shared, ahead):
        for k in ("joystick", "gaze", "fused"):
            np.testing.assert_allclose(b.beliefs[k], a.beliefs[k], rtol=0, atol=1e-12)
        assert b.concern["morsel_1"] == pytest.approx(a.concern["morsel_1"], abs=1e-12)
    assert max(abs(a.beliefs["fused"] - a.beliefs["joystick"]).max() for _, a, _, _ in shared) > 0.05


def test_the_margin_range_reaches_every_obstacles_cost():
    box = BoxObstacle("cup", np.array([0.1, -0.3, 0.1]), np.array([0.04, 0.06, 0.1]))
    for rng_m in ((0.02, 0.09), (0.01, 0.3)):
        oc = ObstacleConfig(concern="fixed", margin_range_m=rng_m, margin_exponent=0.5)
        loop = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", obstacle=oc), obstacles=[box])
        from gazeassist.assist.obstacle import ObstacleCost

        want = ObstacleCost(box, margin_m=oc.margin_m, form=oc.form, margin_exponent=oc.margin_exponent,
                            beta_ref=oc.beta0, margin_range_m=rng_m)
        for beta in (0.01, 0.1, 1.5):
            assert loop._obs[0]["cost"].margin_at(beta) == want.margin_at(beta)
    assert ObstacleCost(box, margin_exponent=0.5, beta_ref=0.1, margin_range_m=(0.01, 0.3)).margin_at(1.5) != \
        ObstacleCost(box, margin_exponent=0.5, beta_ref=0.1, margin_range_m=(0.02, 0.09)).margin_at(1.5)


def test_the_log_keeps_each_steps_beliefs_and_the_goal_names():
    loop = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC))
    outs = []
    for k in range(30):
        t = 0.01 * k
        loop.push_robot(_robot(t, (0.1, -0.3 - 0.002 * k, 0.25)))
        loop.push_joystick(JoystickInput(t, np.array([0.5, -0.5]), 0))
        outs.append(loop.step(t))
    for k in ("joystick", "gaze", "fused"):
        f = loop.log.frame(k)
        assert list(f.columns) == ["timestamp_s", "p_g0", "p_g1", "p_g2"]
        np.testing.assert_array_equal(f[["p_g0", "p_g1", "p_g2"]].to_numpy(), [o.beliefs[k] for o in outs])
    assert loop.log.times_s == [o.t_s for o in outs]
    assert outs[-1].beliefs["joystick"].max() > 0.4  # the stick moved the belief


def test_the_control_period_and_the_fit_worker_reach_the_envelope_and_the_pipeline():
    loop = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", control_hz=50.0))
    assert loop.period_s == loop.safety.period_s == 0.02
    assert loop.gaze is None and loop.gaze_model is None  # no gaze: no pipeline, no model
    th = AssistLoop(_goals(), CAM, NAMES, LoopConfig(fits="thread"))
    try:
        assert th.gaze.executor is th._executor is not None and th.gaze.staged
    finally:
        th.close()


def test_a_stick_beyond_its_range_is_clipped_and_bad_inputs_all_count():
    def user(axes, mode=0):
        loop = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC))
        loop.push_robot(_robot(0.0))
        loop.push_joystick(JoystickInput(0.0, np.array(axes, dtype=float), mode))
        return loop, loop.step(0.0).user_twist

    np.testing.assert_array_equal(user([1.5, -3.0])[1], user([1.0, -1.0])[1])
    np.testing.assert_array_equal(user([1.5, 0.5])[1], user([1.0, 0.5])[1])
    # a rotation mode turns in the hand's frame: the twist is a rotation
    _, u1 = user([0.5, 0.0], 1)
    assert not u1[:3].any() and u1[3:].any()
    loop, _ = user([0.0, 0.0])
    for bad in (JoystickInput(0.1, np.array([np.nan, 0.0]), 0), JoystickInput(0.2, np.zeros(2), 7),
                JoystickInput(0.3, np.zeros(3), 0)):
        loop.push_joystick(bad)
    assert loop.counters["bad_joystick"] == 3


def test_before_any_robot_state_the_loop_assumes_the_origin_at_rest_orientation():
    cfg = LoopConfig(sources=("joystick",), belief="joystick", confidence="none", yield_to_user=False, safety=NOACC)
    a, b = AssistLoop(_goals(), None, (), cfg), AssistLoop(_goals(), None, (), cfg)
    b.push_robot(RobotState(0.0, np.zeros(3), Q, Q))
    for k in range(10):
        t = 0.01 * k
        for loop in (a, b):
            loop.push_joystick(JoystickInput(t, np.array([0.4, 0.3]), 0))
        oa, ob = a.step(t), b.step(t)
        np.testing.assert_array_equal(oa.assisted_twist, ob.assisted_twist)
        for k2 in ("joystick", "fused"):
            np.testing.assert_array_equal(oa.beliefs[k2], ob.beliefs[k2])
    assert not oa.twist.any() and np.abs(oa.assisted_twist).max() > 0  # no robot state: nothing leaves the loop


def test_partial_confidence_blends_the_users_twist_toward_the_assistance():
    n_partial = 0
    for loop, out, pos in _driven_steps("entropy"):
        u, b, s = out.user_twist, out.beliefs["joystick"], out.safety.assistance_scale
        full = np.asarray(loop.assistance.action(pos, Q, u, b), dtype=float)
        if 0.0 < s < 1.0:
            n_partial += 1
            np.testing.assert_allclose(out.assisted_twist, u + s * (full - u), rtol=0, atol=1e-12)
    assert n_partial > 50


def test_agreement_weights_over_confidence_full_blend_each_part():
    from gazeassist.assist.shared_autonomy import action_agreement

    # goals in different places and orientations: neither part agrees in full
    rots = [np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.7071067811865476, 0.7071067811865476])]
    goals = GoalSet([Goal(f"g{i}", np.array([0.1 * i - 0.1, -0.45, 0.08]), rots[i], keypoint=f"g{i}") for i in range(3)])
    for cf in (0.5, 1.0):
        cfg = LoopConfig(sources=("joystick",), belief="joystick", confidence="agreement", confidence_full=cf,
                         yield_to_user=False, safety=NOACC)
        loop = AssistLoop(goals, None, (), cfg)
        pos = np.array([0.1, -0.3, 0.25])
        seen = set()
        for k in range(120):
            t = 0.01 * k
            loop.push_robot(_robot(t, pos))
            loop.push_joystick(JoystickInput(t, 0.3 * STICKS[(k // 20) % len(STICKS)], (k // 20) % 3))
            out = loop.step(t)
            u, b = out.user_twist, out.beliefs["joystick"]
            full = np.asarray(loop.assistance.action(pos, Q, u, b), dtype=float)
            kt, kr = action_agreement(loop.assistance.policies.actions_t(pos, Q, u), b / b.sum())
            wt, wr = min(kt / cf, 1.0), min(kr / cf, 1.0)
            np.testing.assert_allclose(out.assisted_twist[:3], u[:3] + wt * (full[:3] - u[:3]), rtol=0, atol=1e-9)
            np.testing.assert_allclose(out.assisted_twist[3:], u[3:] + wr * (full[3:] - u[3:]), rtol=0, atol=1e-9)
            assert out.safety.assistance_scale == pytest.approx(max(wt, wr), abs=1e-12)
            seen.add((wr < 1.0 and bool(u[3:].any()), cf < kr < 1.0))
        # a partial rotation weight on a rotating stick (cf 1); a weight clipped at 1 (cf 0.5)
        assert (True, False) in seen if cf == 1.0 else any(s[1] for s in seen)


def test_the_tool_position_reaches_the_workspace_rule_and_the_hand_frame_turns_rotation_modes():
    from scipy.spatial.transform import Rotation

    from gazeassist.assist.modal import twist_from_input

    cfg = LoopConfig(sources=("joystick",), belief="joystick", arbitration="none", safety=NOACC)
    loop = AssistLoop(_goals(), None, (), cfg)
    loop.push_robot(_robot(0.0, (0.9, -0.3, 0.25)))  # outside the workspace (x max 0.75)
    loop.push_joystick(JoystickInput(0.0, np.array([1.0, 0.0]), 0))  # further out along +x
    out = loop.step(0.0)
    assert "workspace" in out.safety.reasons and out.twist[0] <= 0.0
    # modes 1 and 2 turn in the hand's frame (the robot's end-effector rotation)
    ee = Rotation.from_euler("xy", [90, 30], degrees=True)
    for mode in (1, 2):
        loop = AssistLoop(_goals(), None, (), cfg)
        loop.push_robot(RobotState(0.0, np.array([0.0, -0.3, 0.25]), Q, ee.as_quat()))
        loop.push_joystick(JoystickInput(0.0, np.array([0.6, -0.2]), mode))
        np.testing.assert_allclose(loop.step(0.0).user_twist, twist_from_input(np.array([0.6, -0.2]), mode, ee), atol=1e-15)
        assert not np.allclose(twist_from_input(np.array([0.6, -0.2]), mode, ee),
                               twist_from_input(np.array([0.6, -0.2]), mode, Rotation.identity()))


def test_the_calibration_window_and_detector_reach_the_pipeline():
    loop = AssistLoop(_goals(), CAM, NAMES, LoopConfig(calibration_s=0.9, detector="ivt"))
    assert (loop.gaze.calibration_s, loop.gaze.detector_name) == (0.9, "ivt")
