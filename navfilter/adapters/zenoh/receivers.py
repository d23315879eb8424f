"""How the daemon takes samples off zenoh: its idle strategies ``sleep`` and ``spin`` (``[daemon] idle``).

Both give the main loop the same interface: ``handler()`` for each subscriber, ``attach``/``detach`` around
the subscribers' life, ``next(timeout_s)`` -> (arrival time, key, payload) or None, ``drain()`` after the
subscribers are undeclared, ``waiting()`` (queue length, None when unknown), ``dropped`` (samples dropped
from a full queue, oldest first).

A payload longer than ``max_payload_bytes`` is never copied out of zenoh: its item carries None instead
(``payload_too_large``), decided on its length alone.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from typing import Callable

import zenoh

_SPIN_SWITCH_S = 0.0005  # interpreter switch interval while spinning: how long a query callback waits for the GIL
QUEUE_CAPACITY = 4096  # samples waiting for the main loop (sleep): ~10 s of a busy ship's sensors, 1-2 s of work
MAX_PAYLOAD_BYTES = 65536  # a sample's payload: an NMEA burst is < 1 KiB, a JsonMeasurement < 1 KiB

Item = tuple[float, str, "bytes | None"]


def _received(clock: Callable[[], float], sample: zenoh.Sample, max_payload_bytes: int) -> Item:
    """(arrival time, key, payload or None when too large) of a sample, time-stamped now."""
    payload = sample.payload
    return clock(), str(sample.key_expr), payload.to_bytes() if len(payload) <= max_payload_bytes else None


class SleepingReceiver:
    """Idle strategy ``sleep``: zenoh's receiving thread time-stamps each sample and puts it on a bounded
    queue (a callback with ``indirect=False``); the main loop blocks on the queue until a sample or a tick.

    A full queue drops its oldest sample (counted in ``dropped``): the newest data is the most useful to a
    filter that is behind, and the link is never back-pressured by a slow daemon."""

    def __init__(self, clock: Callable[[], float], capacity: int = QUEUE_CAPACITY,
                 max_payload_bytes: int = MAX_PAYLOAD_BYTES):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity!r}")
        self._clock, self._max_payload = clock, max_payload_bytes
        self._items: deque = deque(maxlen=capacity)
        self._lock, self._ready = threading.Lock(), threading.Event()
        self.dropped = 0

    def handler(self) -> zenoh.handlers.Callback:
        return zenoh.handlers.Callback(self._on_sample, indirect=False)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.put(_received(self._clock, sample, self._max_payload))

    def put(self, item: Item) -> None:
        """Queue one item; a full queue drops its oldest (``dropped``)."""
        with self._lock:
            if len(self._items) == self._items.maxlen:
                self.dropped += 1
            self._items.append(item)
            self._ready.set()

    def attach(self, subscribers: list) -> None:
        """Nothing to keep: the callbacks fill the queue."""

    def detach(self) -> None:
        """Nothing to undo."""

    def next(self, timeout_s: float) -> Item | None:
        """(arrival time, key, payload) of the next sample, or None after ``timeout_s`` without one."""
        if not self._items:
            self._ready.wait(timeout_s)
        with self._lock:
            if not self._items:
                self._ready.clear()
                return None
            item = self._items.popleft()
            if not self._items:
                self._ready.clear()  # under the lock: a put after this sets it again
            return item

    def drain(self):
        """The samples still queued once the subscribers are undeclared."""
        while True:
            with self._lock:
                if not self._items:
                    return
                item = self._items.popleft()
            yield item

    def waiting(self) -> int:
        return len(self._items)


class SpinningReceiver:
    """Idle strategy ``spin``: zenoh holds the samples in one bounded FIFO channel per subscriber (filled
    without Python, back-pressuring the link when full) and the main loop polls them without ever sleeping.

    It keeps one core busy all the time and buys latency: on a virtual machine each sleep and wake-up
    (a system call) leaves the interpreter's caches and branch predictors cold, and the hand-over to a
    sleeping thread costs a wake-up (docs/zenoh.md, "Latency"). A sample is time-stamped when it is taken
    off its channel: at most one sample's processing after its arrival."""

    dropped = 0  # zenoh's FIFO channel back-pressures instead of dropping

    def __init__(self, clock: Callable[[], float], capacity: int = QUEUE_CAPACITY,
                 max_payload_bytes: int = MAX_PAYLOAD_BYTES):
        self._clock, self._channels, self._switch_s = clock, [], None
        self._capacity, self._max_payload = capacity, max_payload_bytes

    def handler(self) -> zenoh.handlers.FifoChannel:
        return zenoh.handlers.FifoChannel(self._capacity)

    def attach(self, subscribers: list) -> None:
        """Poll these subscribers' channels; the interpreter hands the GIL to a waiting thread (a query's
        callback) after 0.5 ms instead of 5 ms, as the spinning loop never releases it by itself."""
        self._channels = [subscriber.handler for subscriber in subscribers]
        self._switch_s = sys.getswitchinterval()
        sys.setswitchinterval(_SPIN_SWITCH_S)

    def detach(self) -> None:
        if self._switch_s is not None:
            sys.setswitchinterval(self._switch_s)

    def next(self, timeout_s: float) -> Item | None:
        """As SleepingReceiver.next, polling; the channel that gave a sample is polled last next time."""
        channels, deadline = self._channels, time.monotonic() + timeout_s
        while True:
            for i, channel in enumerate(channels):
                sample = channel.try_recv()
                if sample is not None:
                    channels.append(channels.pop(i))
                    return _received(self._clock, sample, self._max_payload)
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
                yield _received(self._clock, sample, self._max_payload)

    def waiting(self) -> None:
        """Unknown: zenoh's channel does not tell its length."""
        return None


RECEIVERS = {"sleep": SleepingReceiver, "spin": SpinningReceiver}
IDLE_STRATEGIES = tuple(RECEIVERS)  # the values of [daemon] idle; the first is the default
