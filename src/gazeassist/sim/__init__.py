"""The simulated eating task (DESIGN.md ``sim/``): MuJoCo Mico world, modal joystick users, gaze and eye tracker, trials."""

from gazeassist.sim.scenario import Scenario, list_scenarios, load_scenario
from gazeassist.sim.world import GOAL_TOLERANCE_M, GOAL_TOLERANCE_RAD, EatingWorld, StepInfo

__all__ = [
    "EatingWorld",
    "GOAL_TOLERANCE_M",
    "GOAL_TOLERANCE_RAD",
    "Scenario",
    "StepInfo",
    "list_scenarios",
    "load_scenario",
]

# Simulated users, gaze, eye tracker and trials (built on the world above).
from gazeassist.sim.eyetracker import EyeTracker, TrackerParams, sample_tracker  # noqa: E402
from gazeassist.sim.gaze_model import GazeContext, GazeModel, GazeParams, sample_gaze_params  # noqa: E402
from gazeassist.sim.trial import (  # noqa: E402
    ControlPolicy,
    ControlState,
    TeleopPolicy,
    TrialConfig,
    TrialResult,
    TrialStreams,
    load_trial,
    run_trial,
)
from gazeassist.sim.user import SimulatedUser, UserInput, UserParams, sample_user  # noqa: E402

__all__ += [
    "ControlPolicy",
    "ControlState",
    "EyeTracker",
    "GazeContext",
    "GazeModel",
    "GazeParams",
    "SimulatedUser",
    "TeleopPolicy",
    "TrackerParams",
    "TrialConfig",
    "TrialResult",
    "TrialStreams",
    "UserInput",
    "UserParams",
    "load_trial",
    "run_trial",
    "sample_gaze_params",
    "sample_tracker",
    "sample_user",
]
