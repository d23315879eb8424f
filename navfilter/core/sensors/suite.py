"""A ship's sensor suite: which devices, where they sit, how they err (``config/sensors/*.toml``).

Sections ``[gps]``, ``[gyrocompass]``, ``[speed_log]``, ``[vru]``, ``[rudder]``, ``[propulsion]``,
``[anemometer]``;
a missing section means the ship has no such device. Keys are the fields of the parameter
dataclasses (SI units, radians); keys ending in ``_deg`` are converted to ``_rad`` here, so the
files can be written in the units a navigator reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from .actuators import PropulsionSensorParams, RudderSensorParams
from .anemometer import AnemometerParams
from .gnss import GnssParams
from .gyrocompass import GyrocompassParams
from .speed_log import SpeedLogParams
from .vru import VruParams

_SECTIONS = {
    "gps": GnssParams,
    "gyrocompass": GyrocompassParams,
    "speed_log": SpeedLogParams,
    "vru": VruParams,
    "rudder": RudderSensorParams,
    "propulsion": PropulsionSensorParams,
    "anemometer": AnemometerParams,  # last: the simulator numbers the devices' random streams in this order
}


@dataclass(frozen=True)
class SensorSuite:
    name: str
    gps: GnssParams | None = None
    gyrocompass: GyrocompassParams | None = None
    speed_log: SpeedLogParams | None = None
    vru: VruParams | None = None
    rudder: RudderSensorParams | None = None
    propulsion: PropulsionSensorParams | None = None
    anemometer: AnemometerParams | None = None

    def devices(self) -> dict[str, Any]:
        """{section name: params} of the devices present."""
        return {name: getattr(self, name) for name in _SECTIONS if getattr(self, name) is not None}


def _degrees_to_radians(key: str, value):
    """`x_deg` -> (`x_rad`, radians); `x_deg_s` -> `x_rad_s`; `x_deg_min` (rate per minute) -> `x_rad_s`."""
    if key.endswith("_deg_min"):
        return key[: -len("_deg_min")] + "_rad_s", math.radians(value) / 60.0
    for suffix, new in (("_deg_s", "_rad_s"), ("_deg", "_rad")):
        if key.endswith(suffix):
            return key[: -len(suffix)] + new, math.radians(value)
    return key, value


def suite_from_mapping(data: Mapping[str, Any], name: str = "custom") -> SensorSuite:
    """Build a SensorSuite from a parsed sensor TOML; unknown sections or keys are errors."""
    unknown = set(data) - set(_SECTIONS) - {"suite"}
    if unknown:
        raise ValueError(f"unknown sensor sections: {sorted(unknown)}; known: {sorted(_SECTIONS)}")
    built = {}
    for section, cls in _SECTIONS.items():
        if section not in data:
            continue
        table = dict(_degrees_to_radians(k, v) for k, v in data[section].items())
        allowed = {f.name for f in fields(cls)}
        bad = set(table) - allowed
        if bad:
            raise ValueError(f"[{section}] unknown keys {sorted(bad)}; allowed: {sorted(allowed)}")
        for key, value in table.items():
            if isinstance(value, list):
                table[key] = tuple(value)
        built[section] = cls(**table)
    return SensorSuite(name=str(data.get("suite", {}).get("name", name)), **built)
