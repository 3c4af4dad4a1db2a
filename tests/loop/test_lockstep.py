"""The lockstep hand-over shared by the simulated and replayed robot links: real threads."""

import threading

import numpy as np

from gazeassist.loop.lockstep import LockstepStateMixin
from gazeassist.loop.replay import robot_state


class _Link(LockstepStateMixin):
    def __init__(self) -> None:
        self._init_lockstep()
        self.running = True

    @property
    def alive(self) -> bool:
        return self.running

    def send(self) -> None:
        with self._cv:
            self._answered()


def _state(t: float):
    return robot_state(t, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(6))


def test_a_published_state_is_answered_by_the_runner_that_waited_for_it():
    link = _Link()
    seen = []

    def runner():
        rs, seq = link.wait_state(0, timeout_s=30.0)
        seen.append((rs.t_s, seq))
        link.send()

    th = threading.Thread(target=runner)
    th.start()
    assert link._publish_and_wait(_state(1.5), timeout_s=30.0) is True
    th.join(30.0)
    assert seen == [(1.5, 1)]
    assert link.read().t_s == 1.5


def test_a_runner_that_attaches_late_still_gets_the_first_state():
    """The arm's short wait for a twist starts only once a runner has asked for a state: a
    runner that starts late (a loaded machine) must not find state 1 answered by nobody."""
    import time

    link = _Link()
    out = []
    arm = threading.Thread(target=lambda: out.append(link._publish_and_wait(_state(0.0), timeout_s=0.01)))
    arm.start()
    time.sleep(0.2)  # the runner starts well after the arm's 0.01 s: the outcome must not depend on it
    rs, seq = link.wait_state(0, timeout_s=30.0)
    link.send()
    arm.join(30.0)
    assert (rs.t_s, seq) == (0.0, 1) and out == [True]


def test_an_unanswered_state_times_out_and_an_old_twist_does_not_answer_a_new_state():
    link = _Link()
    link.wait_state(0, timeout_s=0.0)  # a runner attached (and found no state yet)
    assert link._publish_and_wait(_state(0.0), timeout_s=0.01) is False  # nobody answers
    link.send()  # answers state 1, late
    assert link._publish_and_wait(_state(0.1), timeout_s=0.01) is False  # state 2 is still unanswered
    assert link._seq == 2 and link._cmd_seq == 1


def test_stop_releases_the_arm_thread_without_counting_an_answer():
    link = _Link()
    out = []
    th = threading.Thread(target=lambda: out.append(link._publish_and_wait(_state(0.0), timeout_s=60.0)))
    th.start()
    link.wait_state(0, timeout_s=60.0)  # the state is out: the arm thread now waits for its twist
    with link._cv:
        link._stop.set()
        link._cv.notify_all()
    th.join(60.0)
    assert out == [False]


def test_wait_state_returns_the_newest_state_only_once_it_is_newer():
    link = _Link()
    with link._cv:
        link._publish(_state(0.0))
        link._publish(_state(0.2))
    rs, seq = link.wait_state(0, timeout_s=30.0)
    assert (rs.t_s, seq) == (0.2, 2)
    link.running = False  # the arm thread ended: no wait for a state that will not come
    rs, seq = link.wait_state(2, timeout_s=60.0)
    assert seq == 2 and rs.t_s == 0.2
