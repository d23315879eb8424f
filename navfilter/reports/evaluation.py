"""`navfilter evaluate`: estimate MCAPs against a trial's truth -> table, NEES, NIS, PSDs, plots, report.

Baselines in the same table: raw GPS (each fix, lever arm removed with the true attitude, so the
baseline is not handicapped), plus any further estimate files given with ``--compare``
(e.g. the kinematic filter's replay). The figures are drawn by navfilter.reports.plots.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from navfilter.adapters.mcap.trial_log import iter_messages, read_metadata, read_truth
from navfilter.adapters.nmea0183 import decode
from navfilter.config import load_sensor_suite
from navfilter.core import evaluation
from navfilter.core.filter.navigator import FilterOptions
from navfilter.core.geodesy import Datum
from navfilter.core.sensors.gnss import antenna_offset_ne


SETTLE_S = FilterOptions().alignment_s
"""Statistics, NEES and spectra are of the estimate after the filter's alignment (its calibration states
held from start-up); the figures show the alignment shaded and scale their axes to the settled errors."""
PSD_UNITS = {"north": (1.0, "m"), "east": (1.0, "m"), "heading": (evaluation.QUANTITIES["heading"][3], "deg")}
"""Scale from SI and unit the spectra are shown in (PSD in unit^2/Hz, band RMS in unit); report.json keeps SI."""


def read_estimate(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    rows, health = [], {}
    for msg in iter_messages(path, ["/estimate", "/health"]):
        if msg.topic == "/estimate":
            rows.append((msg.log_time_s, msg.data))
        else:
            health = msg.data
    if not rows:
        raise ValueError(f"{path}: no /estimate channel (make it with navfilter replay --out)")
    cols = {"t": np.array([t for t, _ in rows])}
    for key, value in rows[0][1].items():
        if isinstance(value, (int, float)):
            cols[key] = np.array([float(r[key]) for _, r in rows])
        else:
            cols[key] = np.array([r[key] for _, r in rows])
    return cols, health


def raw_gps_errors(trial: Path, truth: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Raw GGA fixes as a position estimate, decoded from the trial's NMEA channel: each fix moved to the
    reference point (lever arm removed with the true attitude) and its error against the truth."""
    meta = read_metadata(trial)
    datum = Datum(math.radians(float(meta["datum_lat_deg"])), math.radians(float(meta["datum_lon_deg"])))
    suite = load_sensor_suite(meta.get("sensor_suite", "full"))
    lever = suite.gps.lever_arm_m if suite.gps else (0.0, 0.0, 0.0)
    t, north, east = [], [], []
    for msg in iter_messages(trial, [f"/nmea/{suite.gps.source}"] if suite.gps else None):
        try:
            tagged, reading = decode.parse_line(msg.data["line"])
        except decode.NmeaError:
            continue
        if reading.kind != "GGA":
            continue
        n, e, _ = datum.to_ned(reading.values["lat_rad"], reading.values["lon_rad"], 0.0)
        t.append(tagged.t_meas_s)
        north.append(float(n))
        east.append(float(e))
    t = np.array(t)
    ref = evaluation.aligned_truth(t, truth)
    offsets = np.array([antenna_offset_ne(lever, h, r, p)[0]
                        for h, r, p in zip(ref["heading_rad"], ref["roll_rad"], ref["pitch_rad"])])
    fix_n = np.array(north) - offsets[:, 0]
    fix_e = np.array(east) - offsets[:, 1]
    en, ee = fix_n - ref["lf_north_m"], fix_e - ref["lf_east_m"]
    return {"t": t, "north": en, "east": ee, "position": np.hypot(en, ee), "fix_north_m": fix_n, "fix_east_m": fix_e}


def evaluate(estimates: dict[str, Path], trial: Path, report_dir: Path | None = None) -> dict:
    """Evaluate each labelled estimate file against the trial's truth; optionally write the report."""
    truth = read_truth(trial)
    results = {}
    for label, path in estimates.items():
        est, health = read_estimate(path)
        err = evaluation.errors(est, truth)
        settled = est["t"] - est["t"][0] > SETTLE_S
        rate = 1.0 / float(np.median(np.diff(est["t"])))
        nees = evaluation.nees(err, est)
        results[label] = {
            "table": {k: vars(v) for k, v in evaluation.error_table(err, settled).items()},
            "nees": {k: float(np.mean(v[settled])) for k, v in nees.items()},
            "nis": {name: h.get("mean_nis_per_dof") for name, h in health.get("sources", {}).items()
                    if h.get("mean_nis_per_dof") is not None},
            "psd": {k: (f.tolist(), p.tolist()) for k, (f, p) in evaluation.error_spectra(
                {k: v[settled] for k, v in err.items()}, rate).items()},
            "_series": (est, err),
        }
    gps = raw_gps_errors(trial, truth)
    results["raw GPS"] = {"table": {"position": vars(evaluation.stats(gps["position"], 1.0, "m"))}, "nees": {},
                          "nis": {}, "psd": {}, "_series": None}
    if report_dir is not None:
        write_report(results, gps, truth, report_dir, trial)
    return results


def format_table(results: dict) -> str:
    names = list(evaluation.QUANTITIES)
    lines = [f"{'quantity':10s}" + "".join(f"{label:>30s}" for label in results),
             f"{'':10s}" + "".join(f"{'RMS / 95 % / max':>30s}" for _ in results)]
    for name in names:
        cells = []
        for r in results.values():
            s = r["table"].get(name)
            cells.append(f"{s['rms']:9.3f} {s['p95']:8.3f} {s['max']:8.3f} {s['unit']:>3s}" if s else f"{'-':>30s}")
        if any(c.strip() != "-" for c in cells):
            lines.append(f"{name:10s}" + "".join(f"{c:>30s}" for c in cells))
    for label, r in results.items():
        if r["nees"]:
            nees = ", ".join(f"{k} {v:.2f} (dof {evaluation.GROUP_DOF[k]})" for k, v in r["nees"].items())
            lines.append(f"NEES [{label}]: {nees}")
        if r["nis"]:
            lines.append(f"NIS/dof [{label}]: " + ", ".join(f"{k} {v:.2f}" for k, v in sorted(r["nis"].items())))
        for name, (f, p) in r["psd"].items():
            bands = evaluation.band_power(np.array(f), np.array(p))
            scale, unit = PSD_UNITS[name]
            text = ", ".join(f"{lo:g}-{hi:g} Hz {math.sqrt(max(v, 0)) * scale:.3g} {unit}"
                             for lo, hi, v in bands if v > 0)
            lines.append(f"error spectrum [{label}] {name}: rms per band {text}")
    return "\n".join(lines)


def write_report(results: dict, gps: dict, truth: dict, out: Path, trial: Path) -> None:
    """report.md, report.json and the figures (track, errors, psd) in ``out``."""
    from navfilter.reports import plots

    out.mkdir(parents=True, exist_ok=True)
    series = {label: r["_series"] for label, r in results.items() if r["_series"]}
    spectra = {label: r["psd"] for label, r in results.items() if r["psd"]}
    plots.track(series, gps, truth, out / "track.png")
    plots.errors(series, gps, SETTLE_S, out / "errors.png")
    plots.spectra(spectra, PSD_UNITS, SETTLE_S, out / "psd.png")
    si = {"frequency": "Hz", "north": "m^2/Hz", "east": "m^2/Hz", "heading": "rad^2/Hz"}
    clean = {label: {k: v for k, v in r.items() if k != "_series"} | ({"psd_units": si} if r["psd"] else {})
             for label, r in results.items()}
    (out / "report.json").write_text(json.dumps(clean, indent=1))
    (out / "report.md").write_text(f"# Evaluation of {trial.name}\n\n```\n{format_table(results)}\n```\n\n"
                                   "![track](track.png)\n\n![errors](errors.png)\n\n![psd](psd.png)\n")
