"""Goal inference (DESIGN.md ``intent/``): what the user wants, from joystick input and gaze.

Core layer: imports ``base`` (and earlier core layers) only, never io, sim or the CLI.

* :mod:`gazeassist.intent.costs` — per-goal cost-to-go in closed form for straight-line
  motion (Javdani's Huber cost, the seed thesis's Eq. 5.2), values and gradients,
  vectorised over goals x target poses.
* :mod:`gazeassist.intent.joystick` — :class:`JoystickGoalBelief`, the maximum-entropy IRL
  belief over goals from the user's twists (Javdani et al. 2015/2018, seed Sec. 5.2.2).
* gaze goal models (``gaze_constant``, ``gaze_hmm``, ``gaze_duration``) and their fusion
  with the joystick belief (``fusion``, with the optional online joystick check of gaze);
  trust in gaze calibrated on held-out trials (``gaze_trust``: the gaze term's fusion weight).
* :mod:`gazeassist.intent.concern` — concern about an obstacle, r_obs(t), from the labeled
  fixation stream (windowed share vs baseline, learned), and the distance-only baseline.
"""

from gazeassist.intent.costs import GoalCosts, PoseCost, make_pose_cost
from gazeassist.intent.joystick import JoystickGoalBelief

__all__ = ["GoalCosts", "JoystickGoalBelief", "PoseCost", "make_pose_cost"]
