"""navfilter evaluate's report (navfilter.reports): the table and spectra with their units, the files it
writes, the figures' scaling, and matplotlib loaded only when something is drawn.

References: the core's own error series and band powers (navfilter.core.evaluation) recomputed here and
converted by hand, a rotation checked by its inverse, and a synthetic error history whose start-up sigma
is known.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from navfilter.adapters.mcap.trial_log import read_truth
from navfilter.cli import main
from navfilter.core import evaluation as core
from navfilter.reports import evaluation, plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("evaluate")
    trial, est, report = tmp / "trial.mcap", tmp / "est.mcap", tmp / "report"
    assert main(["simulate", "--trial", "zigzag", "--duration", "150", "--seed", "3", "--out", str(trial)]) == 0
    assert main(["replay", str(trial), "--out", str(est), "--quiet"]) == 0
    results = evaluation.evaluate({"model-based": est}, trial, report)
    return trial, est, report, results


def test_the_report_files_are_written(evaluated):
    _, _, report, results = evaluated
    for name in ("track.png", "errors.png", "psd.png"):
        assert (report / name).read_bytes()[:8] == PNG_MAGIC, name
    text = (report / "report.md").read_text()
    assert all(f"({name}.png)" in text for name in ("track", "errors", "psd"))
    saved = json.loads((report / "report.json").read_text())
    assert set(saved) == set(results)
    assert saved["model-based"]["psd_units"]["heading"] == "rad^2/Hz"  # the file keeps SI


def test_spectrum_bands_are_printed_with_units_heading_in_degrees(evaluated):
    trial, est, _, results = evaluated
    series, _ = evaluation.read_estimate(est)
    err = core.errors(series, read_truth(trial))
    settled = series["t"] - series["t"][0] > evaluation.SETTLE_S
    rate = 1 / float(np.median(np.diff(series["t"])))
    f, p = core.error_spectra({k: v[settled] for k, v in err.items()}, rate)["heading"]
    expected = [f"{math.degrees(math.sqrt(v)):.3g}" for _, _, v in core.band_power(f, p) if v > 0]
    table = evaluation.format_table(results)
    line = next(x for x in table.splitlines() if x.startswith("error spectrum [model-based] heading"))
    assert re.findall(r"Hz ([0-9.e+-]+) deg", line) == expected
    for name in ("north", "east"):
        line = next(x for x in table.splitlines() if x.startswith(f"error spectrum [model-based] {name}"))
        assert len(re.findall(r"Hz [0-9.e+-]+ m\b", line)) == line.count("Hz ")


def test_the_raw_gps_fixes_are_near_the_truth_at_the_reference_point(evaluated):
    trial, _, _, _ = evaluated
    truth = read_truth(trial)
    gps = evaluation.raw_gps_errors(trial, truth)
    ref = core.aligned_truth(gps["t"], truth)
    assert gps["fix_north_m"] - ref["lf_north_m"] == pytest.approx(gps["north"])
    assert np.sqrt(np.mean(gps["position"] ** 2)) < 10.0  # a GPS fix, not a lever arm or a datum off


def test_along_and_across_the_base_course_is_a_rotation():
    course = math.radians(30.0)
    along, across = 100.0, 10.0  # 100 m along 030°, then 10 m to starboard (toward 120°)
    north = along * math.cos(course) + across * math.cos(course + math.pi / 2)
    east = along * math.sin(course) + across * math.sin(course + math.pi / 2)
    a, c = plots._along_across(np.array([north]), np.array([east]), (0.0, 0.0), course)
    assert (a[0], c[0]) == pytest.approx((along, across))


def test_the_error_panels_are_scaled_to_the_settled_errors_not_the_start_up_sigma(tmp_path):
    t = np.arange(0.0, 300.0, 0.5)
    rng = np.random.default_rng(0)
    sigma_heading = np.where(t < 60.0, math.radians(40.0), math.radians(0.5))
    est = {"t": t, "sigma_north_m": np.full(t.size, 2.0), "sigma_east_m": np.full(t.size, 2.0),
           "sigma_heading_rad": sigma_heading}
    err = {"north": rng.normal(0, 1.0, t.size), "east": rng.normal(0, 1.0, t.size),
           "heading": rng.normal(0, 1.0, t.size) * sigma_heading / 2}
    gps = {"t": t[::2], "north": rng.normal(0, 2.0, t[::2].size), "east": rng.normal(0, 2.0, t[::2].size)}
    limits = plots.errors({"est": (est, err)}, gps, 60.0, tmp_path / "errors.png")
    assert (tmp_path / "errors.png").read_bytes()[:8] == PNG_MAGIC
    assert 1.0 < limits["heading"] < 2.0  # 2 sigma after the start is 1 deg; the start-up band is 80 deg
    assert 4.0 < limits["north"] < 8.0  # 2 sigma 4 m, GPS fixes' 99th percentile about 5 m


def test_importing_the_cli_and_reports_does_not_load_matplotlib():
    code = ("import sys, navfilter.cli, navfilter.reports.evaluation, navfilter.reports.plots, "
            "navfilter.reports.sysid, navfilter.adapters.sysid_io; "
            "assert 'matplotlib' not in sys.modules, 'matplotlib loaded at import'")
    subprocess.run([sys.executable, "-c", code], check=True)
