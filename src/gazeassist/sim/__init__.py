"""sim layer (see DESIGN.md)."""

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
