"""Benchmark: the navigation filter with an identified ship file against the filter with the true one.

`navfilter bench identify` simulates a day of standard trials for each ship (sea state 3, a current
and a 5 m/s wind, full sensor suite), writes an empirical ship file from the main particulars,
identifies the ship from the trials' NMEA sentences (navfilter identify), and replays fixed-seed
GPS-outage scenarios with the true, the identified and the empirical ship file. It prints the
position error at the end of each outage and the ratio identified / true (issue 5 acceptance:
at most 1.2), and the Williamson validation of every model: track error on reaching the final
course and at the end of the trial (issue 5: 0.05 L), heading RMS. Beside them, the true ship file
run on the simulator's own disturbances (its wind record, current and the sea state's mean wave
drift), which no trials team knows: the floor the validation can reach. Nothing here asserts.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from navfilter.adapters import sysid_io
from navfilter.adapters.bench import _turn_starts, replay_errors, simulate
from navfilter.adapters.mcap.trial_log import read_truth
from navfilter.adapters.replay import Withhold
from navfilter.config import load_ship, resolve_config
from navfilter.core.disturbances import waves
from navfilter.core.ship.params import ShipParams
from navfilter.core.sim.simulator import hull_wave_params
from navfilter.core.sysid import validation

KNOT = 1852.0 / 3600.0
PARTICULARS = {  # name, L, B, T, C_B, rudder area (each), propeller D, twin screw, propulsion model, service speed
    "zeefakkel": ("Zeefakkel", 42.0, 7.5, 2.22, 383.0 / (42.0 * 7.5 * 2.22), 1.04, 1.2, True, "II", 4.63),
    "mariner": ("Mariner", 160.93, 23.17, 7.47, 16622.0 / (160.93 * 23.17 * 7.47), 20.0, 6.7, False, "I", 7.7175),
}
TRIAL_PLAN = (("square", 20), ("natural-stop", 0), ("gradual-stop", 0), ("acceleration", 0), ("turning-circle", 35),
              ("turning-circle", -15), ("zigzag", 10), ("zigzag", -20), ("williamson", 20))
TRIAL_DAY = {"sea_state": 3, "wind": (5.0, math.radians(240.0)), "current": (0.4, math.radians(45.0))}
OUTAGE_SCENARIOS = {  # ship -> (trial, rudder, duration s); the outage starts 30 s before the second turn
    "zeefakkel": ("survey", 0.35, 1500.0), "mariner": ("survey", 0.35, 2600.0)}
OUTAGE_LENGTHS_S = (60.0, 300.0)


def simulate_trial_day(tmp: Path, ship_name: str) -> list[Path]:
    """The standard trials of one identification day (``TRIAL_PLAN``, ``TRIAL_DAY``), one MCAP each."""
    return [simulate(tmp, f"{ship_name}-{i}-{trial}", ship_name=ship_name, trial=trial,
                     rudder_rad=math.radians(rudder), seed=10 + i, heading_rad=math.radians(30.0 * i),
                     **TRIAL_DAY)
            for i, (trial, rudder) in enumerate(TRIAL_PLAN)]


def identify_from_trial_day(tmp: Path, ship_name: str, report_dir: Path | None = None):
    """(empirical TOML, identified TOML, sysid_io.IdentifyResult, trial MCAPs) for one ship, from its main
    particulars and a trial day."""
    particulars = PARTICULARS[ship_name]
    empirical = tmp / f"{ship_name}-empirical.toml"
    sysid_io.from_particulars(*particulars[:8], empirical, propulsion_model=particulars[8],
                              service_speed_mps=particulars[9])
    identified = tmp / f"{ship_name}-identified.toml"
    trials = simulate_trial_day(tmp, ship_name)
    result = sysid_io.identify(trials, empirical, identified, report_dir=report_dir)
    return empirical, identified, result, trials


def true_file_run(result, truth: ShipParams, truth_record: dict | None = None) -> validation.Prediction:
    """The true ship file over the Williamson trial exactly as the identified one was run: from execute, on
    the square's current and the wind the square gives this model. With ``truth_record`` (the trial's truth,
    read_truth) it runs instead on the simulator's own disturbances: the recorded true wind, the true current
    and the mean wave drift of the trial day's sea state (waves from the wind's direction, as simulated)."""
    ident = result.identification
    (label,) = ident.validation
    s = ident.signals[label]
    start = int(np.searchsorted(s.t_s, ident.validation[label]["identified"].t_s[0]))
    average = round(validation.APPROACH_AVERAGE_S)
    if truth_record is None:
        square = [ident.signals[t] for t in ident.steps[0].trials]
        wind = validation.fit_steady_wind(truth, square, ident.current_ne_mps)
        return validation.predict(truth, s, start, ident.current_ne_mps, wind, average_samples=average)
    t = truth_record["t"]
    speed, from_rad = truth_record["wind_speed_mps"], np.unwrap(truth_record["wind_from_rad"])
    current = (float(np.mean(truth_record["current_n_mps"])), float(np.mean(truth_record["current_e_mps"])))
    hs, tp = waves.sea_state_to_hs_tp(TRIAL_DAY["sea_state"])
    sea = waves.realize_waves(hs, tp, TRIAL_DAY["wind"][1], np.random.default_rng(0))
    hull = hull_wave_params(truth)
    return validation.predict(truth, s, start, current,
                              lambda t_s: (float(np.interp(t_s, t, speed)), float(np.interp(t_s, t, from_rad))),
                              average_samples=average,
                              extra_load=lambda heading: waves.mean_drift_force(sea, hull, heading))


def williamson_rows(ship_name: str, result, williamson_path: Path) -> dict[str, validation.Prediction]:
    """Every model's open-loop run over the Williamson trial, the floor first (true_file_run)."""
    truth = load_ship(ship_name)
    (runs,) = result.identification.validation.values()
    return {"true file, the simulator's own disturbances": true_file_run(result, truth, read_truth(williamson_path)),
            "true file, square current and wind": true_file_run(result, truth),
            "identified": runs["identified"], "template + steps 2-3": runs["template + steps 2-3"],
            "empirical (template)": runs["template"]}


def outage_errors(tmp: Path, ship_name: str, ship_files: dict[str, Path]) -> dict[float, dict[str, float]]:
    """{outage length: {ship file label: position error [m] at the end of the GPS outage}} on the ship's
    fixed-seed outage scenario (the GPS-outage rows of ``navfilter bench accuracy``)."""
    trial, rudder, duration = OUTAGE_SCENARIOS[ship_name]
    path = simulate(tmp, f"{ship_name}-{trial}-outage", ship_name=ship_name, trial=trial, rudder_rad=rudder,
                    sea_state=3, seed=7, wind=(8.0, math.radians(200)), current=(0.4, math.radians(45)),
                    duration_s=duration)
    start = _turn_starts(read_truth(path))[1] - 30.0
    errors: dict[float, dict[str, float]] = {}
    for length in OUTAGE_LENGTHS_S:
        errors[length] = {}
        for label, ship_file in ship_files.items():
            est, err, _, truth = replay_errors(path, str(ship_file), "auto", [Withhold("gps", start, start + length)])
            k = int((est["t"] - truth["t"][0] < start + length).sum()) - 1
            errors[length][label] = float(err["position"][k])
    return errors


def bench_identify(ships=("zeefakkel", "mariner"), out=print) -> None:
    out("== GPS outage with the identified ship file (issue 5): position error at the end of the outage [m] ==")
    out("   identification day: " + ", ".join(f"{t} {r:+d}°" if r else t for t, r in TRIAL_PLAN)
        + f"; sea state {TRIAL_DAY['sea_state']}, wind {TRIAL_DAY['wind'][0]:.0f} m/s, current "
        f"{TRIAL_DAY['current'][0]:.1f} m/s; outage scenario: survey, sea state 3, wind 8 m/s, seed 7, "
        "GPS withheld from 30 s before the second turn")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for ship_name in ships:
            empirical, identified, result, trials = identify_from_trial_day(tmp, ship_name)
            length = load_ship(ship_name).length_m
            out(f"{ship_name} Williamson validation (open loop from execute; target: track error at the end "
                f"<= 0.05 L = {0.05 * length:.1f} m): track error at the final course / at the trial end [L], "
                "heading RMS")
            williamson = trials[[trial for trial, _ in TRIAL_PLAN].index("williamson")]
            for label, run in williamson_rows(ship_name, result, williamson).items():
                final_s, end_s = run.t_s[run.manoeuvre_end_index] - run.t_s[0], run.t_s[-1] - run.t_s[0]
                out(f"   {label:44s} {run.manoeuvre_track_error_m / length:6.3f} / "
                    f"{run.end_track_error_m / length:6.3f}  {math.degrees(run.heading_rms_rad):5.2f} deg  "
                    f"(final course {final_s:.0f} s, end {end_s:.0f} s)")
            files = {"true": resolve_config("ships", ship_name), "identified": identified, "empirical": empirical}
            for length, row in outage_errors(tmp, ship_name, files).items():
                ratio = row["identified"] / max(row["true"], 1e-9)
                out(f"{ship_name:10s} GPS {length:4.0f} s: true {row['true']:6.1f}  identified {row['identified']:6.1f}"
                    f"  empirical {row['empirical']:6.1f}   identified/true {ratio:.2f} "
                    f"({'within' if ratio <= 1.2 else 'OUTSIDE'} the 20 % allowance)")
