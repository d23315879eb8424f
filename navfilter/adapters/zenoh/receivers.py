"""How the daemon takes samples off zenoh: its idle strategies ``sleep`` and ``spin`` (``[daemon] idle``).

Both give the main loop the same interface: ``handler()`` for each subscriber, ``attach``/``detach`` around
the subscribers' life, ``next(timeout_s)`` -> (arrival time, key, payload) or None, ``drain()`` after the
subscribers are undeclared, ``waiting()`` (queue length, None when unknown).
"""

from __future__ import annotations

import queue
import sys
import time
from typing import Callable

import zenoh

_SPIN_CAPACITY = 100_000  # samples zenoh may hold for a spinning daemon before it back-pressures the link
_SPIN_SWITCH_S = 0.0005  # interpreter switch interval while spinning: how long a query callback waits for the GIL


def _received(clock: Callable[[], float], sample: zenoh.Sample) -> tuple[float, str, bytes]:
    """(arrival time, key, payload) of a sample, time-stamped now: what the main loop processes."""
    return clock(), str(sample.key_expr), sample.payload.to_bytes()


class SleepingReceiver:
    """Idle strategy ``sleep``: zenoh's receiving thread time-stamps each sample and puts it on an unbounded
    queue (a callback with ``indirect=False``); the main loop blocks on the queue until a sample or a tick."""

    def __init__(self, clock: Callable[[], float]):
        self._clock, self._queue = clock, queue.SimpleQueue()

    def handler(self) -> zenoh.handlers.Callback:
        return zenoh.handlers.Callback(self._on_sample, indirect=False)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._queue.put(_received(self._clock, sample))

    def attach(self, subscribers: list) -> None:
        """Nothing to keep: the callbacks fill the queue."""

    def detach(self) -> None:
        """Nothing to undo."""

    def next(self, timeout_s: float) -> tuple[float, str, bytes] | None:
        """(arrival time, key, payload) of the next sample, or None after ``timeout_s`` without one."""
        try:
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def drain(self):
        """The samples still queued once the subscribers are undeclared."""
        while not self._queue.empty():
            yield self._queue.get_nowait()

    def waiting(self) -> int:
        return self._queue.qsize()


class SpinningReceiver:
    """Idle strategy ``spin``: zenoh holds the samples in one bounded FIFO channel per subscriber (filled
    without Python, back-pressuring the link when full) and the main loop polls them without ever sleeping.

    It keeps one core busy all the time and buys latency: on a virtual machine each sleep and wake-up
    (a system call) leaves the interpreter's caches and branch predictors cold, and the hand-over to a
    sleeping thread costs a wake-up (docs/zenoh.md, "Latency"). A sample is time-stamped when it is taken
    off its channel: at most one sample's processing after its arrival."""

    def __init__(self, clock: Callable[[], float]):
        self._clock, self._channels, self._switch_s = clock, [], None

    def handler(self) -> zenoh.handlers.FifoChannel:
        return zenoh.handlers.FifoChannel(_SPIN_CAPACITY)

    def attach(self, subscribers: list) -> None:
        """Poll these subscribers' channels; the interpreter hands the GIL to a waiting thread (a query's
        callback) after 0.5 ms instead of 5 ms, as the spinning loop never releases it by itself."""
        self._channels = [subscriber.handler for subscriber in subscribers]
        self._switch_s = sys.getswitchinterval()
        sys.setswitchinterval(_SPIN_SWITCH_S)

    def detach(self) -> None:
        if self._switch_s is not None:
            sys.setswitchinterval(self._switch_s)

    def next(self, timeout_s: float) -> tuple[float, str, bytes] | None:
        """As SleepingReceiver.next, polling; the channel that gave a sample is polled last next time."""
        channels, deadline = self._channels, time.monotonic() + timeout_s
        while True:
            for i, channel in enumerate(channels):
                sample = channel.try_recv()
                if sample is not None:
                    channels.append(channels.pop(i))
                    return _received(self._clock, sample)
            if time.monotonic() >= deadline:
                return None

    def drain(self):
        """The samples still in the channels once the subscribers are undeclared (then a channel raises when
        empty)."""
        for channel in self._channels:
            while True:
                try:
                    sample = channel.try_recv()
                except zenoh.ZError:
                    break
                if sample is None:
                    break
                yield _received(self._clock, sample)

    def waiting(self) -> None:
        """Unknown: zenoh's channel does not tell its length."""
        return None




RECEIVERS = {"sleep": SleepingReceiver, "spin": SpinningReceiver}
IDLE_STRATEGIES = tuple(RECEIVERS)  # the values of [daemon] idle; the first is the default
