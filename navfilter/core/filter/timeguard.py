"""Bounded time: a line's measurement time is accepted only within a window of the stream's own recent times.

The reference is the median of the last ``keep`` accepted times, across all sources: one line, or a burst
shorter than half of them, cannot move it, whatever time it carries. A time more than ``ahead_s`` after the
reference is ``future_time``, more than ``behind_s`` before it ``past_time``; neither is added to the
reference, so the good lines that follow a burst are judged as if the burst had not come, and the horizon
(which accepted times drive) never moves by more than ``ahead_s`` in one line.

A real jump of the stream's time (a text log joined from two recordings, a clock corrected) is taken once
the lines off the window agree with each other: ``jump_after`` of them in a row, with no accepted line between,
from at least two sources, spanning at least ``jump_span_s`` of their own time (a burst of copies of one
line, or one source's, is never a jump). The navigator bounds what is left (its horizon moves at most
``max_advance_s`` per call), so even an accepted jump cannot start a runaway prediction.
"""

from __future__ import annotations

from collections import deque

from .health import Reason

MAX_STEP_S = 5.0
"""Default ``ahead_s``: the largest forward step of the stream's time one line may make."""
MAX_BEHIND_S = 10.0
"""Default ``behind_s``: older lines than this behind the reference cannot be fused (the filter's history)."""


class TimeGuard:
    def __init__(self, ahead_s: float = MAX_STEP_S, behind_s: float = MAX_BEHIND_S, jump_after: int = 20,
                 jump_span_s: float = 0.2, keep: int = 9):
        self.ahead_s, self.behind_s, self.jump_after, self.jump_span_s = ahead_s, behind_s, jump_after, jump_span_s
        self._recent: deque[float] = deque(maxlen=keep)
        self._off: deque[tuple[float, str]] = deque(maxlen=jump_after)
        self.jumps = 0

    def reference(self) -> float | None:
        """The median of the recent accepted times (None before the first)."""
        recent = self._recent
        if not recent:
            return None
        ordered = sorted(recent)
        return ordered[len(ordered) // 2]

    def check(self, t_s: float, source: str) -> Reason | None:
        """None (accepted: the time joins the reference) or why ``t_s`` is off the stream's time."""
        ref = self.reference()
        if ref is None or ref - self.behind_s <= t_s <= ref + self.ahead_s:
            self._recent.append(t_s)
            self._off.clear()
            return None
        off = self._off
        off.append((t_s, source))
        if len(off) == self.jump_after:
            times = sorted(t for t, _ in off)
            median = times[len(times) // 2]
            agree = times[-1] - times[0] <= self.ahead_s and abs(t_s - median) <= self.ahead_s
            if agree and times[-1] - times[0] >= self.jump_span_s and len({s for _, s in off}) >= 2:
                self._recent.clear()
                self._recent.extend(times[-self._recent.maxlen:])
                off.clear()
                self.jumps += 1
                return None
        return Reason.FUTURE_TIME if t_s > ref else Reason.PAST_TIME
