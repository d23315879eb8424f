"""The wind input's state machine: when the anemometer's wind load is in the process model.

    off --first reading--> active --older than max_age_s--> folded --reading--> active
                             ^  |
                             +--+ reading: low-passed into the held wind (gated against it)

A reading forms the true wind at the state (wind_input.reading) and is gated against the held wind;
``lockout_after`` gated readings in a row are believed (the held wind restarts from the reading, a
``wind_reset`` event). Going active folds the last load back out of the force states (if it went into
them) and narrows their prior; going stale folds the load into them (``wind_input_lost``). The
covariance interval is propagated before each switch, since the process noise changes with it. All of it
is held in the filter state (Inputs' wind fields, the rejections in a row), so a rewind repeats it.
"""

from __future__ import annotations

import math

from navfilter.core.measurement import Measurement
from navfilter.core.sensors.suite import SensorSuite
from navfilter.core.ship.params import ShipParams

from . import ekf, wind_input
from .fusion import Fusion
from .health import Reason, SourceHealth
from .model import ProcessModel
from .options import FilterOptions
from .outputs import Output
from .propagation import Propagator
from .state import FilterState


class WindSwitch:
    def __init__(self, ship: ShipParams, suite: SensorSuite, options: FilterOptions, process: ProcessModel,
                 propagator: Propagator, fusion: Fusion):
        self.ship, self.params, self.options, self.noise = ship, suite.anemometer, options.wind, options.noise
        self.process, self.propagator, self.fusion = process, propagator, fusion
        self._gate = ekf.chi2_gate(2, options.wind.gate_probability)

    def reading(self, st: FilterState, m: Measurement, h: SourceHealth, outputs: list[Output]) -> None:
        """A relative wind reading -> the true wind over ground at the state, gated against the held wind and
        low-passed into it; the first one (or the first after the wind went stale) switches the wind load on."""
        if st.t_s is None:
            self.fusion.rejected(st, m, h, Reason.BEFORE_INIT)
            return
        opts, inputs, att = self.options, st.inputs, st.vru.estimate
        roll, pitch, roll_rate = (att.roll_rad, att.pitch_rad, att.roll_rate_rad_s) if att.valid else (0.0, 0.0, 0.0)
        rates, _ = self.process.derivative(st.x, inputs, st.model_based)
        new = wind_input.reading(self.params, opts, inputs, m.values["speed_mps"], m.values["angle_rad"], st.x,
                                 rates, roll, pitch, roll_rate)
        if not (math.isfinite(new.north_mps) and math.isfinite(new.east_mps)):
            self.fusion.rejected(st, m, h, Reason.NUMERICAL)
            return
        restart = new.nis > self._gate
        if restart:  # a wind that stays off the held one for lockout_after readings is believed
            if st.rejections_in_row.get((m.source, m.kind), 0) + 1 < opts.lockout_after:
                self.fusion.rejected(st, m, h, Reason.GATE)
                return
            outputs.append(Output("event", m.t_meas_s, {"event": "wind_reset", "stream": f"{m.source}:wind"}))
        activate = not inputs.wind_active
        if activate:
            self.propagator.flush_covariance(st)
        wind_input.hold(opts, inputs, new, m.t_meas_s, restart)
        if activate:
            inputs.wind_active = True
            if inputs.wind_folded:
                wind_input.fold(self.ship, st.x, inputs, -1.0)
                inputs.wind_folded = False
            wind_input.narrow_force_prior(st.p, self.noise)
        self.fusion.accepted(st, m, h)

    def stale(self, st: FilterState) -> bool:
        """The held wind is older than its max age (checked at every step boundary)."""
        return st.inputs.wind_active and st.t_s - st.inputs.t_wind_s > self.options.max_age_s

    def lost(self, st: FilterState, outputs: list[Output]) -> None:
        """The held wind went stale: its load moves into the force states (wind_input.fold)."""
        self.propagator.flush_covariance(st)
        inputs = st.inputs
        wind_input.fold(self.ship, st.x, inputs, 1.0)
        inputs.wind_active, inputs.wind_folded = False, True
        outputs.append(Output("event", st.t_s, {"event": "wind_input_lost", "age_s": st.t_s - inputs.t_wind_s}))
