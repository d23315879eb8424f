"""`navfilter demo`: self-contained (daemon, player, live table in one process on a free loopback port),
finishes by itself well under a minute and reports the accuracy against the trial's truth."""

import math
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from navfilter.adapters.mcap.trial_log import read_truth
from navfilter.service_demo import DEMO_TRIAL, accuracy

REPO = Path(__file__).resolve().parents[1]


def truth_states(offset_north_m=0.0, heading_offset_deg=0.0, every=10):
    """Estimates equal to the trial's low-frequency truth, shifted by known errors."""
    truth = read_truth(DEMO_TRIAL)
    rows = list(zip(truth["t"], truth["lf_north_m"], truth["lf_east_m"], truth["lf_heading_rad"]))[::every]
    return [{"t": float(t), "north_m": float(n) + offset_north_m, "east_m": float(e),
             "heading_rad": math.remainder(float(h) + math.radians(heading_offset_deg), 2 * math.pi)}
            for t, n, e, h in rows]


def test_accuracy_is_zero_on_the_truth_and_the_offset_when_shifted():
    states = truth_states()
    exact = accuracy(states, DEMO_TRIAL)
    assert exact["position_rms_m"] == pytest.approx(0.0, abs=1e-9) and exact["heading_max_deg"] < 1e-9
    shifted = accuracy(truth_states(3.0, -2.0), DEMO_TRIAL)
    assert shifted["position_rms_m"] == pytest.approx(3.0) and shifted["position_max_m"] == pytest.approx(3.0)
    assert shifted["heading_rms_deg"] == pytest.approx(2.0) and shifted["heading_max_deg"] == pytest.approx(2.0)
    assert exact["states"] == shifted["states"] == sum(1 for s in states if s["t"] - states[0]["t"] > 30)


def test_demo_runs_by_itself_and_reports_accuracy_against_the_truth():
    wall = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "navfilter.cli", "demo"], cwd=REPO, capture_output=True, text=True,
                          timeout=90)
    wall = time.monotonic() - wall
    assert done.returncode == 0, done.stderr
    assert wall < 45.0  # 272 s of trial at 20x plus start-up
    out = done.stdout
    rows = [line.split() for line in out.splitlines() if re.match(r"\s+\d+\.\d\s+5\d\.\d{6}\s", line)]
    times = [float(row[0]) for row in rows]
    assert times[:28] == [10.0 * k for k in range(28)]  # one table row per 10 s of trial time, in order
    assert {row[5] for row in rows[1:]} == {"full"}
    estimates = re.search(r"(\d+) estimates over (\d+) s of trial", out)
    assert int(estimates[1]) == 2719 and int(estimates[2]) == 272
    acc = re.search(r"position RMS ([\d.]+) m, max ([\d.]+) m; heading RMS ([\d.]+) deg, max ([\d.]+) deg", out)
    position_rms, position_max, heading_rms, heading_max = map(float, acc.groups())
    assert position_rms < 2.0 and position_max < 5.0  # GPS: 1.5 m coloured + 0.5 m white
    assert heading_rms < 0.5 and heading_max < 2.0
    assert np.isfinite([position_rms, heading_rms]).all()
