"""The navigation engine: measurement queue, time logic, EKF, integrity, outputs (pure, no clocks).

Time: every measurement is fused at its own measurement time. ``push`` queues; ``advance(t_h)``
fuses everything measured up to the horizon t_h in time order, propagating the continuous
model between measurements in sub-steps, and emits an estimate at each output-grid time the
timeline passes. The caller chooses the horizon: replay uses the log's arrival times minus a
fusion delay, the daemon its clock minus the same delay — so live and replayed results agree.
Each estimate is also handed to ``on_state`` (optional) the moment it is made, before the
measurement that carried the timeline past its grid time is fused: a live publisher sends it at
once instead of after the whole step (the returned outputs are the same either way).
A measurement older than the fused time but inside ``history_s`` rewinds: the state is
restored from the snapshot before it and the later measurements are fused again; older ones
are rejected as late. Deterministic: same measurements in the same order -> same outputs.

Frames: the state's position is north/east in the tangent plane of a working datum; its heading, velocities,
current and GPS error are about the local north, as the devices measure them. Away from the datum the
plane's north turns from the local one by the meridian convergence (about s tan(lat) / R at a distance s) and
the plane leaves the earth (s^2 / 2R), so a ship on passage would see its GPS track bend away from its own
velocity (east along 60 N at 10 m/s: 7.5 m off in latitude after 24 km, 23.5 m after 66 km). The working datum
therefore follows the ship: beyond ``recentre_m`` from it (10 km: wider than every simulated trial, so the
simulator's flat world never sees it) it moves to the estimate, the positions of the state and of the
history are re-expressed exactly, and the gyrocompass models take the new latitude. The published
north_m / east_m stay about the first datum (the output datum); latitude and longitude are the position.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from navfilter.core.angles import wrap_pi
from navfilter.core.geodesy import Datum
from navfilter.core.measurement import Kind, Measurement
from navfilter.core.sensors.suite import SensorSuite
from navfilter.core.ship.params import ShipParams

from . import ekf, wind_input
from .health import HealthMonitor, HealthPolicy, Reason
from .model import ProcessModel, ProcessNoise
from .state import N_STATES, Inputs, S
from .updates import Attitude, MeasurementModels, NoiseInflation
from .vru_filter import VruFilter
from .wind_input import WindInputOptions

CALIBRATION_STATES = (S.CURRENT_N, S.CURRENT_E, S.GPS_BIAS_N, S.GPS_BIAS_E, S.GYRO_BIAS, S.GYRO_LOOP,
                      S.GYRO_LOOP_RATE, S.LOG_SCALE, S.LOG_OFFSET_U, S.LOG_OFFSET_V, S.RUDDER_OFFSET, S.FORCE_U,
                      S.FORCE_V, S.FORCE_R)
"""Slow sensor and disturbance states: held during the alignment after start-up, so a poor initial
guess of position, heading or speed is not absorbed by them (Wulder 7.3.2.3: initial errors)."""
GYRO_CONSIDERED = tuple(i for i in range(N_STATES) if i not in (S.HEADING, S.R, S.GYRO_BIAS, S.GYRO_LOOP,
                                                                 S.GYRO_LOOP_RATE, S.V, S.FORCE_V, S.FORCE_R,
                                                                 S.RUDDER_OFFSET, S.WAVE_YAW, S.WAVE_YAW_RATE))
"""States a gyrocompass update does not correct (Schmidt consider states): heading and rate carry no usable
information about position, surge speed, current or the log and GPS errors, and the coloured wave yaw in
them would otherwise leak into those through the model's correlations during dead reckoning. They do correct
what the yaw dynamics tie them to: sway, the sway and yaw forces and the rudder offset. Measured (Zeefakkel
zig-zag, 600 s approach, GPS and log lost): 60 s 11.7 -> 1.0 m, 300 s 27 -> 20 m; survey heading RMS 0.47 deg."""
_GYRO_FROZEN = {aligning: tuple(sorted(set(CALIBRATION_STATES if aligning else ()) | set(GYRO_CONSIDERED)))
                for aligning in (False, True)}
"""States held in a heading or ROT update, during the alignment or after it (computed once, not per update)."""
FILTERED_KINDS = (Kind.POSITION, Kind.GROUND_VELOCITY, Kind.HEADING, Kind.RATE_OF_TURN, Kind.WATER_SPEED)
# kind groups of the hot path as frozensets: one hash, where a tuple costs a slow enum look-up per member
_FILTERED = frozenset(FILTERED_KINDS)
_HELD_INPUTS = frozenset((Kind.RUDDER, Kind.SHAFT, Kind.TORQUE))
_GYRO_KINDS = frozenset((Kind.HEADING, Kind.RATE_OF_TURN))
_LAGGED_KINDS = frozenset((Kind.RATE_OF_TURN, Kind.WATER_SPEED))  # output lags of the ROT and the log
DEVICE_OF_KIND = {
    Kind.POSITION: "gps", Kind.GROUND_VELOCITY: "gps", Kind.POSITION_SIGMA: "gps", Kind.HEADING: "gyrocompass",
    Kind.RATE_OF_TURN: "gyrocompass", Kind.WATER_SPEED: "speed_log", Kind.ATTITUDE: "vru", Kind.RUDDER: "rudder",
    Kind.SHAFT: "propulsion", Kind.TORQUE: "propulsion", Kind.WIND: "anemometer",
}
_RANGES = {  # physical sanity limits per value name (SI)
    "lat_rad": math.pi / 2, "lon_rad": math.pi, "sog_mps": 50.0, "cog_rad": 2 * math.pi, "heading_rad": 2 * math.pi,
    "rate_rad_s": 0.5, "long_mps": 30.0, "trans_mps": 15.0, "roll_rad": 1.2, "pitch_rad": 0.8, "heave_m": 30.0,
    "rudder_rad": 1.2, "rps": 50.0, "pitch_percent": 150.0, "torque_nm": 1e8, "speed_mps": 60.0, "angle_rad": math.pi,
}


@dataclass(frozen=True)
class FilterOptions:
    model: str = "auto"  # auto: ship model while inputs are fresh, else kinematic; or "kinematic"
    gate_probability: float = 0.9999
    output_period_s: float = 0.1
    max_substep_s: float = 0.2
    max_cov_step_s: float = 0.5
    input_max_age_s: float = 3.0
    history_s: float = 10.0
    timeouts_s: dict = field(default_factory=lambda: {
        "position": 3.0, "ground_velocity": 3.0, "heading": 2.0, "rate_of_turn": 2.0, "water_speed": 5.0,
        "attitude": 2.0, "rudder": 3.0, "shaft": 5.0, "torque": 5.0, "position_sigma": 5.0, "wind": 10.0})
    health: HealthPolicy = HealthPolicy()
    noise: ProcessNoise = ProcessNoise()
    inflation: NoiseInflation = NoiseInflation()
    wind: WindInputOptions = WindInputOptions()  # the anemometer as a known wind-load input (with [anemometer])
    initial_sigma: dict = field(default_factory=lambda: {
        "position_m": 100.0, "heading_rad": math.radians(30.0), "velocity_mps": 2.0, "rate_rad_s": 0.02,
        "current_mps": 0.5, "gps_bias_m": 2.0, "gyro_bias_rad": math.radians(0.5), "gyro_loop_rad": math.radians(0.5),
        "log_scale": 0.03, "log_offset_mps": 0.1, "rudder_offset_rad": math.radians(1.0)})
    jump_report_m: float = 10.0
    lockout_after: dict = field(default_factory=lambda: {"heading": 30, "rate_of_turn": 30, "position": 180})
    # consecutive gate rejections after which a stream's states are re-opened (position: 3 min of a stable
    # jump is believed; a 200 m jump for 30 s is not)
    alignment_s: float = 60.0  # after start-up the calibration states are held (considered, not estimated)
    noise_adaptation_gain: float = 0.02
    noise_scale_range: tuple[float, float] = (1.0, 25.0)  # unmodelled-motion variance / its nominal
    wave_scale_range: tuple[float, float] = (0.01, 100.0)  # wave-yaw variance / its nominal (0.3 deg)^2
    wave_adaptation_gain: float = 0.002  # per ROT (5 Hz): a ~100 s memory, longer than the wave groups
    initial_state: dict | None = None  # overrides of the first state (tests: start from a poor guess)
    recentre_m: float = 10_000.0  # the working datum moves to the estimate beyond this distance (module docstring)
    extra_variance: dict = field(default_factory=dict)  # "<source>:<kind>" -> variance added to R (e.g. a
    # quantised heading: step^2 / 12), for devices whose error the sensor TOML does not describe


def _invalid_values(values) -> Reason | None:
    """NON_FINITE if a value is not a finite number, else OUT_OF_RANGE if one is beyond its physical limit."""
    out_of_range = False
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            return Reason.NON_FINITE
        limit = _RANGES.get(name)
        out_of_range = out_of_range or (limit is not None and abs(value) > limit)
    return Reason.OUT_OF_RANGE if out_of_range else None


def _copy_source(h):
    return replace(h, rejections=h.rejections.copy())


@dataclass(frozen=True)
class Output:
    kind: str  # "state" | "event"
    t_s: float
    values: dict


@dataclass
class _Snapshot:
    t_s: float
    x: np.ndarray
    p: np.ndarray
    inputs: Inputs
    next_output_s: float
    pending_inputs: list
    cov_dt: float
    cov_model_based: bool
    noise_scale: dict


class Navigator:
    def __init__(self, ship: ShipParams, suite: SensorSuite, datum: Datum, options: FilterOptions = FilterOptions(),
                 on_state: Callable[[Output], None] | None = None):
        self.ship, self.suite, self.datum, self.options, self.on_state = ship, suite, datum, options, on_state
        self.output_datum = datum  # published north_m / east_m are about it; self.datum is the working one
        self.process = ProcessModel(ship, suite, options.noise, datum.lat_rad)
        self.measurements = MeasurementModels(suite, datum, options.inflation, options.noise.wave_yaw_omega_rad_s,
                                              options.noise.wave_yaw_damping)
        self.vru = VruFilter(suite.vru)
        self.health = HealthMonitor(options.health, options.timeouts_s)
        self.inputs = Inputs()
        self.x = np.zeros(N_STATES)
        self.p = np.eye(N_STATES)
        self.t_s: float | None = None  # fused time
        self._queue: list[tuple[float, int, Measurement]] = []
        self._seq = 0
        self._history: list[_Snapshot] = []
        self._processed: list[tuple[float, int, Measurement]] = []
        self._last_key: dict[tuple, float] = {}
        self._gga_sources: set[str] = set()
        self._primary: dict[str, str] = {d: p.source for d, p in suite.devices().items()}
        self._init: dict[str, Measurement] = {}
        self._next_output_s = math.inf
        self._emitted_until = -math.inf
        self._last_fix_s = -math.inf
        self._pending_inputs: list[Measurement] = []
        self._t_initialised = math.inf
        self._noise_scale: dict[tuple, float] = {}
        self._counted: set[int] = set()  # sequence numbers already processed once (health counted)
        self._cov_dt = 0.0
        self._cov_model_based = False
        self._model_based = False
        self._gates = {dof: ekf.chi2_gate(dof, options.gate_probability) for dof in (1, 2, 3)}
        self._floor = np.full(N_STATES, 1e-12)
        self._ceiling = np.full(N_STATES, 1e12)
        self._ceiling[[S.HEADING]] = math.pi**2
        self._ceiling[[S.U, S.V]] = 100.0
        self._ceiling[[S.CURRENT_N, S.CURRENT_E]] = 25.0
        self._ceiling[[S.WAVE_YAW, S.WAVE_YAW_RATE]] = math.radians(20.0) ** 2
        self._wind_gate = ekf.chi2_gate(2, options.wind.gate_probability) if suite.anemometer else math.inf

    # ----------------------------------------------------------------------------- input side
    def push(self, m: Measurement) -> None:
        """Queue a measurement (validated here; rejections are counted, never raised)."""
        kind = m.kind.value
        health = self.health.received(m.source, kind, m.t_meas_s)
        invalid = Reason.NON_FINITE if not math.isfinite(m.t_meas_s) else _invalid_values(m.values)
        if invalid is not None:
            self.health.rejected(health, invalid)
            return
        key = (m.source, kind, bool(m.values.get("from_rmc")))
        if self._last_key.get(key) == m.t_meas_s:
            self.health.rejected(health, Reason.DUPLICATE)
            return
        self._last_key[key] = m.t_meas_s
        device = DEVICE_OF_KIND[m.kind]
        primary = self._primary.setdefault(device, m.source)
        if m.source != primary:
            self.health.rejected(health, Reason.NOT_SELECTED)
            return
        if self.t_s is not None and m.t_meas_s < self.t_s:
            if not self._history or m.t_meas_s < self._history[0].t_s:
                self.health.rejected(health, Reason.LATE)
                return
            self._rewind(m.t_meas_s)
        self._seq += 1
        heapq.heappush(self._queue, (m.t_meas_s, self._seq, m))

    def advance(self, t_horizon_s: float) -> list[Output]:
        """Fuse every queued measurement measured at or before the horizon; return the new outputs."""
        outputs: list[Output] = []
        while self._queue and self._queue[0][0] <= t_horizon_s:
            item = heapq.heappop(self._queue)
            self._processed.append(item)
            first = item[1] not in self._counted
            self._counted.add(item[1])
            # a measurement fused again after a rewind is counted once: its second pass reports to a scratch monitor
            live = self.health
            if not first:
                self.health = HealthMonitor(self.options.health, self.options.timeouts_s)
                self.health.sources = {k: _copy_source(v) for k, v in live.sources.items()}
            try:
                self._process(item[2], outputs)
            finally:
                self.health = live
        if self.t_s is not None:
            period = self.options.output_period_s
            k = round(t_horizon_s / period)  # only grid times need a state; the tolerance is in seconds because
            if k * period > t_horizon_s + 1e-6:  # the quotient of a UNIX time and the period is only good to ~1e-5
                k -= 1
            grid = k * period
            if grid > self.t_s:
                self._predict_to(grid, outputs)
        return outputs

    def flush(self) -> list[Output]:
        """Fuse everything still queued (the queue is a heap: its last element is not the latest)."""
        return self.advance(max(item[0] for item in self._queue)) if self._queue else []

    # ----------------------------------------------------------------------------- time logic
    def _rewind(self, t_s: float) -> None:
        while len(self._history) > 1 and self._history[-1].t_s > t_s:
            self._history.pop()
        snap = self._history[-1]
        self.x, self.p, self.t_s = snap.x.copy(), snap.p.copy(), snap.t_s
        self.inputs = Inputs(**vars(snap.inputs))
        self._next_output_s = snap.next_output_s
        self._pending_inputs = list(snap.pending_inputs)
        self._cov_dt, self._cov_model_based = snap.cov_dt, snap.cov_model_based
        self._noise_scale = dict(snap.noise_scale)
        # a snapshot at grid time T is taken before the measurements at T (or within the 1e-6 s grid snap) are
        # fused, so those are fused again too
        again = [item for item in self._processed if item[0] >= snap.t_s - 1e-6]
        self._processed = [item for item in self._processed if item[0] < snap.t_s - 1e-6]
        for item in again:
            heapq.heappush(self._queue, item)

    def _snapshot(self) -> None:
        self._history.append(_Snapshot(self.t_s, self.x.copy(), self.p.copy(), Inputs(**vars(self.inputs)),
                                       self._next_output_s, list(self._pending_inputs), self._cov_dt,
                                       self._cov_model_based, dict(self._noise_scale)))
        cutoff = self.t_s - self.options.history_s
        while len(self._history) > 2 and self._history[1].t_s < cutoff:
            self._history.pop(0)
        while self._processed and self._processed[0][0] < self._history[0].t_s:
            self._counted.discard(self._processed.pop(0)[1])

    def _predict_to(self, t_s: float, outputs: list[Output]) -> None:
        """Propagate the mean in sub-steps (grid times are step boundaries; held inputs change only there)
        and accumulate the covariance interval, flushed before updates and at least every max_cov_step_s."""
        opts = self.options
        period = opts.output_period_s
        nearest = round(t_s / period) * period
        if abs(nearest - t_s) < 1e-6:
            t_s = nearest  # a measurement on the grid (float rounding of UNIX times): no extra sub-step
        while self.t_s < t_s:
            self._apply_pending_inputs()
            if self.inputs.wind_active and self.t_s - self.inputs.t_wind_s > opts.wind.max_age_s:
                self._wind_stale(outputs)
            target = min(t_s, self._next_output_s, self.t_s + opts.max_substep_s)
            dt = target - self.t_s
            self._model_based = (opts.model != "kinematic"
                                 and self.inputs.complete(self.ship, self.t_s, opts.input_max_age_s)
                                 and self._model_plausible())
            if dt > 0:
                if self._model_based != self._cov_model_based:
                    self._flush_covariance()
                x, f0 = self.process.step_mean(self.x, self.inputs, self._model_based, dt)
                if ekf.all_finite(x):
                    x[S.HEADING] = wrap_pi(x[S.HEADING])
                    self.x = x
                else:
                    self.health.rejected(None, Reason.NUMERICAL)
                self._cov_dt += dt
                self._cov_model_based = self._model_based
                u, v, r = self.x[S.U], self.x[S.V], self.x[S.R]
                self.vru.propagate_error(target, f0[S.U] - v * r, f0[S.V] + u * r)
            self.t_s = target
            if self._cov_dt >= opts.max_cov_step_s:
                self._flush_covariance()
            if self.t_s >= self._next_output_s:
                if self.t_s > self._emitted_until:  # published before the snapshot is copied (latency)
                    state = self._state_output()
                    outputs.append(state)
                    self._emitted_until = self.t_s
                    if self.on_state is not None:
                        self.on_state(state)
                if math.hypot(self.x[S.NORTH], self.x[S.EAST]) > opts.recentre_m:
                    self._recentre(outputs)
                self._snapshot()
                self._next_output_s = (round(self._next_output_s / period) + 1) * period

    def _recentre(self, outputs: list[Output]) -> None:
        """Move the working datum to the estimate (module docstring): north/east of the state and of every
        snapshot go through latitude and longitude to the new tangent plane; the other states are about the
        local north already. The position covariance is kept (the planes differ by the convergence over
        recentre_m, 0.1 deg at 10 km and 52 N: below the heading's own accuracy)."""
        old, distance = self.datum, float(math.hypot(self.x[S.NORTH], self.x[S.EAST]))
        lat, lon, _ = old.to_geodetic(float(self.x[S.NORTH]), float(self.x[S.EAST]), 0.0)
        new = Datum(lat, lon)
        for x in [self.x] + [snap.x for snap in self._history]:
            north, east, _ = new.to_ned(*old.to_geodetic(float(x[S.NORTH]), float(x[S.EAST]), 0.0))
            x[S.NORTH], x[S.EAST] = float(north), float(east)
        self.datum = self.measurements.datum = new
        self.process.lat_rad = lat
        outputs.append(Output("event", self.t_s, {"event": "datum_moved", "lat_rad": lat, "lon_rad": lon,
                                                  "distance_m": distance}))

    def _model_plausible(self) -> bool:
        """Guard: the ship model only runs inside its envelope (inputs within the ship's limits, speed within
        twice the service speed); outside it — e.g. a wrong ship file or engine rpm taken as shaft rpm — the
        filter falls back to the kinematic model rather than integrate a diverging prediction."""
        pr = self.ship.propulsion
        return (self.inputs.rps is None or abs(self.inputs.rps) <= 1.5 * pr.max_rps) and \
            abs(self.x[S.U]) <= 2.0 * self.ship.service_speed_mps

    def _flush_covariance(self) -> None:
        if self._cov_dt <= 0.0:
            return
        p = self.process.propagate_covariance(self.x, self.p, self.inputs, self._cov_model_based, self._cov_dt)
        if ekf.all_finite(p):
            self.p = ekf.bound_covariance(p, self._floor, self._ceiling)
        else:
            self.health.rejected(None, Reason.NUMERICAL)
        self._cov_dt = 0.0

    def _apply_pending_inputs(self) -> None:
        while self._pending_inputs and self._pending_inputs[0].t_meas_s <= self.t_s:
            self._hold_input(self._pending_inputs.pop(0))

    # ----------------------------------------------------------------------------- measurements
    def _process(self, m: Measurement, outputs: list[Output]) -> None:
        health = self.health.source(m.source, m.kind.value)
        if m.kind in _HELD_INPUTS:
            # held inputs take effect at the next step boundary (<= one output period later): causal and cheap
            if self.t_s is None:
                self._hold_input(m)
            else:
                self._pending_inputs.append(m)
            self.health.accepted(health, m.t_meas_s)
            return
        if m.kind in _FILTERED and self.t_s is not None:
            self._predict_to(m.t_meas_s, outputs)
            self._flush_covariance()
        if m.kind is Kind.ATTITUDE:
            self.vru.update(m.t_meas_s, m.values.get("roll_rad", 0.0), m.values.get("pitch_rad", 0.0),
                            m.values.get("heave_m"))
            self.inputs.roll_lf_rad = self.vru.estimate.roll_lf_rad
            self.health.accepted(health, m.t_meas_s)
        elif m.kind in _FILTERED:
            if self.t_s is None:
                self._try_initialise(m, health, outputs)
            else:
                self._fuse(m, health, outputs)
        elif m.kind is Kind.WIND and self.suite.anemometer is not None and not m.values.get("true_wind"):
            self._wind_reading(m, health, outputs)
        else:
            self.health.accepted(health, m.t_meas_s)  # informational (GST, wind): used for health only

    def _hold_input(self, m: Measurement) -> None:
        v, inputs = m.values, self.inputs
        if m.kind is Kind.RUDDER:
            inputs.rudder_rad, inputs.t_rudder_s = v["rudder_rad"], m.t_meas_s
        elif m.kind is Kind.SHAFT:
            inputs.rps, inputs.t_propulsion_s = v["rps"], m.t_meas_s
            if "pitch_percent" in v:
                inputs.pitch_ratio = v["pitch_percent"] / 100.0 * self.ship.propulsion.max_pitch_ratio
            elif self.ship.propulsion.model == "I":
                inputs.pitch_ratio = self.ship.propulsion.max_pitch_ratio
        elif m.kind is Kind.TORQUE:
            inputs.torque_nm = v["torque_nm"]

    def _wind_reading(self, m: Measurement, health, outputs) -> None:
        """A relative wind reading -> the true wind over ground at the state, gated against the held wind and
        low-passed into it; the first one (or the first after the wind went stale) switches the wind load on."""
        if self.t_s is None:
            self.health.rejected(health, Reason.BEFORE_INIT)
            return
        opts, inputs, att = self.options.wind, self.inputs, self._attitude()
        rates, _ = self.process.derivative(self.x, inputs, self._model_based)
        new = wind_input.reading(self.suite.anemometer, opts, inputs, m.values["speed_mps"], m.values["angle_rad"],
                                 self.x, rates, att.roll_rad, att.pitch_rad, att.roll_rate_rad_s)
        if not (math.isfinite(new.north_mps) and math.isfinite(new.east_mps)):
            self.health.rejected(health, Reason.NUMERICAL)
            return
        restart = new.nis > self._wind_gate
        if restart:  # a wind that stays off the held one for lockout_after readings is believed
            if health.consecutive_rejections + 1 < opts.lockout_after:
                self.health.rejected(health, Reason.GATE)
                return
            outputs.append(Output("event", m.t_meas_s, {"event": "wind_reset", "stream": f"{m.source}:wind"}))
        activate = not inputs.wind_active
        if activate:
            self._flush_covariance()
        wind_input.hold(opts, inputs, new, m.t_meas_s, restart)
        if activate:
            inputs.wind_active = True
            if inputs.wind_folded:
                wind_input.fold(self.ship, self.x, inputs, -1.0)
                inputs.wind_folded = False
            wind_input.narrow_force_prior(self.p, self.options.noise)
        self.health.accepted(health, m.t_meas_s)

    def _wind_stale(self, outputs) -> None:
        """The held wind is older than its max age: its load moves into the force states (wind_input.fold)."""
        self._flush_covariance()
        wind_input.fold(self.ship, self.x, self.inputs, 1.0)
        self.inputs.wind_active, self.inputs.wind_folded = False, True
        outputs.append(Output("event", self.t_s, {"event": "wind_input_lost",
                                                  "age_s": self.t_s - self.inputs.t_wind_s}))

    def _attitude(self) -> Attitude:
        e = self.vru.estimate
        return Attitude(e.roll_rad, e.pitch_rad, e.roll_rate_rad_s) if e.valid else Attitude()

    def _fuse(self, m: Measurement, health, outputs) -> None:
        if m.kind is Kind.POSITION:
            if not m.values.get("from_rmc"):
                self._gga_sources.add(m.source)
            elif m.source in self._gga_sources:
                self.health.accepted(health, m.t_meas_s)  # the same fix already came as GGA
                return
        if m.kind is Kind.POSITION and m.values.get("quality", 1) == 0:
            self.health.rejected(health, Reason.LOW_QUALITY)
            return
        rates = None
        if m.kind in _LAGGED_KINDS:
            rates, _ = self.process.derivative(self.x, self.inputs, self._model_based)
        model = self.measurements.build(m, self.x, self._attitude(), rates)
        if model is None:
            self.health.rejected(health, Reason.INCOMPLETE)
            return
        gate = self._gates.get(len(model.z))
        north_before, east_before = self.x[S.NORTH], self.x[S.EAST]
        stream = (m.source, m.kind)
        scale = self._noise_scale.get(stream, 1.0)
        aligning = m.t_meas_s - self._t_initialised < self.options.alignment_s
        r = model.R if model.motion is None else model.R + scale * model.motion
        extra = self.options.extra_variance.get(f"{m.source}:{m.kind.value}")
        if extra:
            r = r + np.eye(len(model.z)) * extra
        if m.kind in _GYRO_KINDS:
            frozen = _GYRO_FROZEN[aligning]
        else:
            frozen = CALIBRATION_STATES if aligning else ()
        x, p, innovation = ekf.update(self.x, self.p, model.z, model.h, model.H, r, model.angle_rows, gate, frozen)
        if m.kind is Kind.RATE_OF_TURN:
            self.inputs.wave_variance_scale = self._adapted(self.inputs.wave_variance_scale, innovation, gate,
                                                            self.options.wave_scale_range,
                                                            self.options.wave_adaptation_gain)
        elif model.motion is not None:
            self._noise_scale[stream] = self._adapted(scale, innovation, gate, self.options.noise_scale_range,
                                                      self.options.noise_adaptation_gain)
        if not innovation.accepted:
            reason = {"gate": Reason.GATE, "singular": Reason.SINGULAR}.get(innovation.reason, Reason.NON_FINITE)
            self.health.rejected(health, reason)
            self._recover_from_lockout(m, health, outputs)
            return
        if not (ekf.all_finite(x) and ekf.all_finite(p)):
            self.health.rejected(health, Reason.NUMERICAL)
            return
        x[S.HEADING] = wrap_pi(x[S.HEADING])
        self.x, self.p = x, ekf.bound_covariance(p, self._floor, self._ceiling)
        self.health.accepted(health, m.t_meas_s, innovation.nis, innovation.dof)
        if m.kind is Kind.POSITION:
            jump = float(np.hypot(self.x[S.NORTH] - north_before, self.x[S.EAST] - east_before))
            if jump > self.options.jump_report_m:
                outputs.append(Output("event", m.t_meas_s, {"event": "position_reset", "delta_m": jump,
                                                            "after_s": m.t_meas_s - self._last_fix_s}))
            self._last_fix_s = m.t_meas_s

    def _recover_from_lockout(self, m: Measurement, health, outputs) -> None:
        """A stream gated out for ``lockout_after`` consecutive measurements while consistent with itself means the
        estimate, not the sensor, is wrong (e.g. a heading lost in a turn): re-open the covariance of what it
        measures, so the next measurement is fused, and report the reset."""
        limit = self.options.lockout_after.get(m.kind.value)
        if limit is None or health.consecutive_rejections < limit:
            return
        states = {Kind.HEADING: (S.HEADING,), Kind.RATE_OF_TURN: (S.R,), Kind.POSITION: (S.NORTH, S.EAST),
                  Kind.GROUND_VELOCITY: (S.U, S.V), Kind.WATER_SPEED: (S.U, S.V)}[m.kind]
        sig = self.options.initial_sigma
        floor = {S.HEADING: sig["heading_rad"], S.R: sig["rate_rad_s"], S.NORTH: sig["position_m"],
                 S.EAST: sig["position_m"], S.U: sig["velocity_mps"], S.V: sig["velocity_mps"]}
        for i in states:
            self.p[i, :] = 0.0
            self.p[:, i] = 0.0
            self.p[i, i] = floor[i] ** 2
        outputs.append(Output("event", m.t_meas_s, {"event": "covariance_reset",
                                                    "stream": f"{m.source}:{m.kind.value}",
                                                    "rejections_in_row": health.consecutive_rejections}))
        health.consecutive_rejections = 0

    def _adapted(self, scale: float, innovation, gate: float | None, bounds: tuple[float, float],
                 gain: float) -> float:
        """Innovation-based noise adaptation (Mehra 1972, covariance matching): the mean NIS per dof is driven
        to 1 by scaling the one uncertain part of the innovation covariance — the unmodelled-motion variance of
        a stream (wave surge, sway, heave: sea-state dependent, nominal in NoiseInflation; the device's own
        noise is known and never scaled), or for the ROT the wave-yaw process noise (the wave yaw is a state).
        Gated innovations count at the gate value, so a too-small variance cannot lock itself out; a real
        outlier moves the scale by at most one gain step."""
        if gain <= 0.0 or not math.isfinite(innovation.nis):
            return scale
        nis = min(innovation.nis, gate) if gate is not None else innovation.nis
        ratio = nis / innovation.dof
        return min(max(scale * (1.0 + gain * (ratio - 1.0)), bounds[0]), bounds[1])

    def _try_initialise(self, m: Measurement, health, outputs) -> None:
        """Wulder 7.3.2.3: start from the first valid position and heading, with a wide covariance."""
        self._init[m.kind.value] = m
        self.health.rejected(health, Reason.BEFORE_INIT)
        if "position" not in self._init or "heading" not in self._init:
            return
        pos, heading = self._init["position"], self._init["heading"]
        north, east, _ = self.datum.to_ned(pos.values["lat_rad"], pos.values["lon_rad"], 0.0)
        x = np.zeros(N_STATES)
        x[S.NORTH], x[S.EAST], x[S.HEADING] = float(north), float(east), heading.values["heading_rad"]
        if "water_speed" in self._init:
            x[S.U] = self._init["water_speed"].values["long_mps"]
        elif "ground_velocity" in self._init:
            x[S.U] = self._init["ground_velocity"].values["sog_mps"]
        if "rate_of_turn" in self._init:
            x[S.R] = self._init["rate_of_turn"].values["rate_rad_s"]
        for name, value in (self.options.initial_state or {}).items():
            x[getattr(S, name.upper())] += value
        sig = self.options.initial_sigma
        var = np.zeros(N_STATES)
        var[[S.NORTH, S.EAST]] = sig["position_m"] ** 2
        var[S.HEADING] = sig["heading_rad"] ** 2
        var[[S.U, S.V]] = sig["velocity_mps"] ** 2
        if "water_speed" not in self._init and "ground_velocity" not in self._init:
            # no speed seen yet (u starts at 0): anywhere in the ship's envelope, up to twice its service speed (the
            # model's plausibility limit), so a ship under way passes the gates of its first log and GPS velocity
            var[S.U] = max(var[S.U], (2.0 * self.ship.service_speed_mps) ** 2)
        var[S.R] = sig["rate_rad_s"] ** 2
        var[[S.CURRENT_N, S.CURRENT_E]] = sig["current_mps"] ** 2
        var[[S.GPS_BIAS_N, S.GPS_BIAS_E]] = sig["gps_bias_m"] ** 2
        var[S.GYRO_BIAS] = sig["gyro_bias_rad"] ** 2
        var[S.GYRO_LOOP] = sig["gyro_loop_rad"] ** 2
        var[S.GYRO_LOOP_RATE] = (sig["gyro_loop_rad"] * 2 * math.pi / 5064.0) ** 2
        var[S.LOG_SCALE] = sig["log_scale"] ** 2
        var[[S.LOG_OFFSET_U, S.LOG_OFFSET_V]] = sig["log_offset_mps"] ** 2
        var[S.RUDDER_OFFSET] = sig["rudder_offset_rad"] ** 2
        noise = self.options.noise
        var[S.FORCE_U] = noise.force_surge_sigma_mps2**2
        var[S.FORCE_V] = noise.force_sway_sigma_mps2**2
        var[S.FORCE_R] = noise.force_yaw_sigma_rad_s2**2
        var[S.WAVE_YAW] = noise.wave_yaw_sigma_rad**2
        var[S.WAVE_YAW_RATE] = (noise.wave_yaw_omega_rad_s * noise.wave_yaw_sigma_rad) ** 2
        self.x, self.p, self.t_s = x, np.diag(var), m.t_meas_s
        self._t_initialised = m.t_meas_s
        period = self.options.output_period_s
        self._next_output_s = math.ceil(self.t_s / period - 1e-9) * period
        self._last_fix_s = pos.t_meas_s
        self._snapshot()
        outputs.append(Output("event", m.t_meas_s, {"event": "initialised", "north_m": float(x[S.NORTH]),
                                                    "east_m": float(x[S.EAST]), "heading_rad": float(x[S.HEADING]),
                                                    "u_mps": float(x[S.U])}))

    # ----------------------------------------------------------------------------- outputs
    def mode(self, t_s: float) -> tuple[str, float]:
        """(mode, seconds since the last accepted GPS fix): full, dead_reckoning, no_heading, model_only."""
        gps = self.health.available("position", t_s, self._primary.get("gps"))
        heading = self.health.available("heading", t_s, self._primary.get("gyrocompass"))
        if gps:
            mode = "full" if heading else "no_heading"
        else:
            mode = "dead_reckoning" if heading else "model_only"
        return mode, t_s - self._last_fix_s

    def _state_output(self) -> Output:
        """The estimate at the fused time (on Python floats: the same values as numpy's scalars, cheaper)."""
        x, t = self.x.tolist(), self.t_s
        sd = np.sqrt(self.p.diagonal()).tolist()
        self.health.check_timeouts(t)
        mode, since_fix = self.mode(t)
        lat, lon, _ = self.datum.to_geodetic(x[S.NORTH], x[S.EAST], 0.0)
        north, east = x[S.NORTH], x[S.EAST]
        if self.datum is not self.output_datum:
            north, east = (float(c) for c in self.output_datum.to_ned(lat, lon, 0.0)[:2])
        ch, sh = math.cos(x[S.HEADING]), math.sin(x[S.HEADING])
        v_n = x[S.U] * ch - x[S.V] * sh + x[S.CURRENT_N]
        v_e = x[S.U] * sh + x[S.V] * ch + x[S.CURRENT_E]
        e = self.vru.estimate
        values = {
            "lat_rad": lat, "lon_rad": lon, "north_m": north, "east_m": east,
            "heading_rad": x[S.HEADING], "sog_mps": math.hypot(v_n, v_e), "cog_rad": math.atan2(v_e, v_n),
            "u_mps": x[S.U], "v_mps": x[S.V], "r_radps": x[S.R],
            "heading_total_rad": wrap_pi(x[S.HEADING] + x[S.WAVE_YAW]),
            "r_total_radps": x[S.R] + x[S.WAVE_YAW_RATE], "wave_yaw_rad": x[S.WAVE_YAW],
            "wave_yaw_sigma_rad": self.options.noise.wave_yaw_sigma_rad * math.sqrt(self.inputs.wave_variance_scale),
            "current_n_mps": x[S.CURRENT_N], "current_e_mps": x[S.CURRENT_E],
            "roll_rad": e.roll_rad, "pitch_rad": e.pitch_rad, "heave_m": e.heave_m,
            "sigma_north_m": sd[S.NORTH], "sigma_east_m": sd[S.EAST],
            "sigma_heading_rad": sd[S.HEADING], "sigma_u_mps": sd[S.U], "sigma_v_mps": sd[S.V],
            "sigma_r_radps": sd[S.R], "sigma_current_mps": math.hypot(sd[S.CURRENT_N], sd[S.CURRENT_E]),
            "mode": mode, "time_since_fix_s": since_fix, "process_model": "model" if self._model_based else "kinematic",
            "gps_bias_n_m": x[S.GPS_BIAS_N], "gps_bias_e_m": x[S.GPS_BIAS_E],
            "gyro_error_rad": x[S.GYRO_BIAS] + x[S.GYRO_LOOP], "log_scale": x[S.LOG_SCALE],
            "log_offset_u_mps": x[S.LOG_OFFSET_U], "rudder_offset_rad": x[S.RUDDER_OFFSET],
        }
        if self.suite.anemometer is not None:
            values.update(wind_input.wind_values(self.inputs))
        return Output("state", t, values)

    def health_report(self) -> dict:
        t = self.t_s or 0.0
        mode, since_fix = self.mode(t)
        return {"t": t, "mode": mode, "time_since_fix_s": since_fix, "rejections": dict(self.health.rejections),
                "sources": {name: h.as_dict(t) for name, h in self.health.sources.items()}}
