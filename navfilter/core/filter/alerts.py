"""Alerts: typed, per stream, with the states of IMO MSC.252(83) / the bridge alert management (BAM):
active (raised, not yet acknowledged), acknowledged (still true, the operator has seen it), cleared (the
condition is gone; kept so the report says what happened and since when).

Pure bookkeeping: the detectors raise and clear, an operator acknowledges; the list is published in the
health report. An alert raised again while cleared becomes active again (a new since time).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class AlertId(str, Enum):
    FROZEN = "frozen"  # a sensor repeating one value while the ship moves or turns (detectors.py)
    PERSISTENT_GATING = "persistent_gating"  # a stream rejected by its gate run after run (a step or a drift)


class AlertState(str, Enum):
    ACTIVE = "active"
    ACKNOWLEDGED = "acknowledged"
    CLEARED = "cleared"


@dataclass
class Alert:
    id: AlertId
    stream: str  # "<source>:<kind>"
    state: AlertState
    since_s: float  # raised at
    changed_s: float  # its state last changed at

    def as_dict(self) -> dict:
        return {"id": self.id.value, "stream": self.stream, "state": self.state.value, "since_s": self.since_s,
                "changed_s": self.changed_s}


class AlertList:
    def __init__(self):
        self._alerts: dict[tuple[AlertId, str], Alert] = {}

    def raise_(self, alert_id: AlertId, stream: str, t_s: float) -> None:
        a = self._alerts.get((alert_id, stream))
        if a is None or a.state is AlertState.CLEARED:
            self._alerts[(alert_id, stream)] = Alert(alert_id, stream, AlertState.ACTIVE, t_s, t_s)

    def clear(self, alert_id: AlertId, stream: str, t_s: float) -> None:
        a = self._alerts.get((alert_id, stream))
        if a is not None and a.state is not AlertState.CLEARED:
            a.state, a.changed_s = AlertState.CLEARED, t_s

    def acknowledge(self, alert_id: AlertId, stream: str, t_s: float) -> bool:
        """The operator saw it: True if there was an active alert to acknowledge."""
        a = self._alerts.get((alert_id, stream))
        if a is None or a.state is not AlertState.ACTIVE:
            return False
        a.state, a.changed_s = AlertState.ACKNOWLEDGED, t_s
        return True

    def state(self, alert_id: AlertId, stream: str) -> AlertState | None:
        a = self._alerts.get((alert_id, stream))
        return None if a is None else a.state

    def standing(self, stream: str) -> bool:
        """Any alert of the stream not cleared."""
        return any(a.stream == stream and a.state is not AlertState.CLEARED for a in self._alerts.values())

    def as_list(self) -> list[dict]:
        return [a.as_dict() for a in self._alerts.values()]
