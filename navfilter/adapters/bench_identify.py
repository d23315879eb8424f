"""Benchmark: the navigation filter with an identified ship file against the filter with the true one.

`navfilter bench identify` simulates a day of standard trials for each ship (sea state 3, a current
and a 5 m/s wind, full sensor suite), writes an empirical ship file from the main particulars,
identifies the ship from the trials' NMEA sentences (navfilter identify), and replays fixed-seed
GPS-outage scenarios with the true, the identified and the empirical ship file. It prints the
position error at the end of each outage and the ratio identified / true (issue 5 acceptance:
at most 1.2). Nothing here asserts: numbers only.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from navfilter.adapters import sysid_io
from navfilter.adapters.bench import _turn_starts, replay_errors, simulate
from navfilter.adapters.mcap.trial_log import read_truth
from navfilter.adapters.replay import Withhold
from navfilter.config import resolve_config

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


def identify_from_trial_day(tmp: Path, ship_name: str, report_dir: Path | None = None) -> tuple[Path, Path]:
    """(empirical, identified) ship TOML paths for one ship, from its main particulars and a trial day."""
    particulars = PARTICULARS[ship_name]
    empirical = tmp / f"{ship_name}-empirical.toml"
    sysid_io.from_particulars(*particulars[:8], empirical, propulsion_model=particulars[8],
                              service_speed_mps=particulars[9])
    identified = tmp / f"{ship_name}-identified.toml"
    sysid_io.identify(simulate_trial_day(tmp, ship_name), empirical, identified, report_dir=report_dir)
    return empirical, identified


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
            empirical, identified = identify_from_trial_day(tmp, ship_name)
            files = {"true": resolve_config("ships", ship_name), "identified": identified, "empirical": empirical}
            for length, row in outage_errors(tmp, ship_name, files).items():
                ratio = row["identified"] / max(row["true"], 1e-9)
                out(f"{ship_name:10s} GPS {length:4.0f} s: true {row['true']:6.1f}  identified {row['identified']:6.1f}"
                    f"  empirical {row['empirical']:6.1f}   identified/true {ratio:.2f} "
                    f"({'within' if ratio <= 1.2 else 'OUTSIDE'} the 20 % allowance)")
