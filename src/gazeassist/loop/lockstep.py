"""The state/twist hand-over of a lockstep robot link: one state out, one twist back.

A lockstep link (the in-process simulated arm, a replayed trial) steps its arm on its own
thread and, at every control step, publishes the arm's state and waits for the runner's
twist that answers it; the runner (:class:`~gazeassist.live.runtime.runner.LiveRunner`)
waits for a state newer than the one it last answered (:meth:`LockstepStateMixin.wait_state`).
Both sides meet on one condition variable; the sequence numbers say which state a twist
answers, so a twist that arrives late never answers a newer state.

The arm's wall-clock wait for a twist (``timeout_s``) guards against a runner that stopped
answering; it starts only once a runner has asked for a state. Before that the arm waits
for a runner to attach, up to :data:`ATTACH_TIMEOUT_S`: a runner that starts late on a
loaded machine must not find the first states gone (answered by nobody, with zero twists).

:class:`LockstepStateMixin` holds that hand-over once for every such link. A class using it
calls :meth:`_init_lockstep` in its constructor, defines ``alive`` (its arm thread is
running), and marks each twist as the answer to the newest state with :meth:`_answered`
inside ``send`` (holding ``self._cv``).
"""

from __future__ import annotations

import threading

from gazeassist.loop.interfaces import RobotState

#: Wall seconds a lockstep arm waits for a runner's first ``wait_state`` before it steps on
#: without one (missed commands, zero twists).
ATTACH_TIMEOUT_S = 60.0


class LockstepStateMixin:
    """The newest published state, its sequence number, and the state the newest twist answers."""

    def _init_lockstep(self) -> None:
        self._cv = threading.Condition()
        self._state: RobotState | None = None
        self._seq = 0  # states published
        self._cmd_seq = 0  # the state the newest twist answers
        self._stop = threading.Event()
        self._attached = False  # a runner has asked for a state (wait_state)

    def _publish(self, state: RobotState) -> int:
        """Make ``state`` the newest (arm thread; caller holds ``self._cv``); its sequence number."""
        self._state = state
        self._seq += 1
        self._cv.notify_all()
        return self._seq

    def _publish_and_wait(self, state: RobotState, timeout_s: float) -> bool:
        """Publish ``state`` and wait at most ``timeout_s`` wall seconds for the twist answering it.

        True when that twist came; False at the timeout or when the link is stopped (the arm
        thread then counts a missed command and holds still)."""
        with self._cv:
            seq = self._publish(state)
            if not self._attached:
                self._cv.wait_for(lambda: self._attached or self._stop.is_set(), timeout=ATTACH_TIMEOUT_S)
            self._cv.wait_for(lambda: self._cmd_seq >= seq or self._stop.is_set(), timeout=timeout_s)
            return self._cmd_seq >= seq

    def _answered(self) -> None:
        """The twist being sent answers the newest state (``send``; caller holds ``self._cv``)."""
        self._cmd_seq = self._seq
        self._cv.notify_all()

    def wait_state(self, after_seq: int, timeout_s: float) -> tuple[RobotState | None, int]:
        """The newest state and its number once it is newer than ``after_seq``, or at the
        timeout (``timeout_s`` wall seconds), the arm thread's end or ``close()``."""
        with self._cv:
            if not self._attached:
                self._attached = True
                self._cv.notify_all()
            self._cv.wait_for(lambda: self._seq > after_seq or not self.alive or self._stop.is_set(), timeout=timeout_s)
            return self._state, self._seq

    def read(self) -> RobotState | None:
        """The newest state (None before the first)."""
        with self._cv:
            return self._state
