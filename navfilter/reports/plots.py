"""The evaluation figures (navfilter evaluate --report): track, errors against time, error spectra.

Drawn for a navigator: every axis labelled with its unit, every line, band and marker in a legend, the
filter's alignment shaded and the axes scaled to the settled errors (the start-up sigma of tens of
degrees would flatten the rest), and a track whose extent shows the manoeuvre. matplotlib is imported
inside the functions, so importing this module loads nothing heavy.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

ELONGATED = 4.0
"""A track whose bounding box is longer than this many times its width (a zig-zag, a straight run) is drawn
along and across its base course, the cross-track axis stretched so the manoeuvre fills the panel; a
rounder one (a turning circle, a Williamson turn) as a chart, north up at equal scale."""
ROBUST_PERCENTILE = 99.0
"""The error panels' y range covers this percentile of the settled |error| and 2 sigma (plus a margin)."""


def pyplot():
    """matplotlib's pyplot on the file-only Agg backend, imported when a figure is drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _base_course(north: np.ndarray, east: np.ndarray) -> float:
    """Course from the first to the last point of the reference track (rad, clockwise from north)."""
    return math.atan2(east[-1] - east[0], north[-1] - north[0])


def _along_across(north, east, origin, course) -> tuple[np.ndarray, np.ndarray]:
    """Distance along the base course and to starboard of it (m)."""
    dn, de = np.asarray(north) - origin[0], np.asarray(east) - origin[1]
    c, s = math.cos(course), math.sin(course)
    return dn * c + de * s, -dn * s + de * c


_STRETCH = "{stretch}"  # in a track title: replaced by the drawn cross-track stretch when the figure is saved


def draw_track(ax, tracks: list[tuple[str, np.ndarray, np.ndarray, str, dict]], title: str) -> bool:
    """Tracks (label, north m, east m, matplotlib format, style), all in the extent with margins, and the
    first's (the reference's) start. An elongated reference (``ELONGATED``) is drawn along and across its base
    course, else north up at equal scale. Returns whether it is drawn along the base course."""
    north, east = np.asarray(tracks[0][1]), np.asarray(tracks[0][2])
    height, width = np.ptp(north), np.ptp(east)
    elongated = max(height, width) > ELONGATED * max(min(height, width), 1.0)
    course, origin = _base_course(north, east), (north[0], east[0])

    def project(n, e):  # to plot coordinates: (along, across) the base course, or (east, north)
        return _along_across(n, e, origin, course) if elongated else (np.asarray(e), np.asarray(n))

    for label, n, e, fmt, style in tracks[1:] + tracks[:1]:  # the reference drawn last, on top
        ax.plot(*project(n, e), fmt, label=label, **style)
    ax.plot(*project(north[:1], east[:1]), "k^", ms=7, label="start")
    x, y = (np.concatenate(v) for v in zip(*(project(t[1], t[2]) for t in tracks)))
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    mx, my = 0.05 * max(np.ptp(x), 1.0), 0.15 * max(np.ptp(y), 1.0)
    ax.set_xlim(x.min() - mx, x.max() + mx)
    ax.set_ylim(y.min() - my, y.max() + my)
    ax.grid(alpha=0.3)
    if elongated:
        ax.set_xlabel(f"along the base course {math.degrees(course) % 360:03.0f}° [m]")
        ax.set_ylabel("cross-track, + to starboard [m]")
        ax.set_title(f"{title} along its base course (cross-track scale ×{_STRETCH})")
    else:
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_title(f"{title} (north up, equal scale)")
    return elongated


def save(fig, path: Path) -> None:
    """Save and close; a track title's cross-track stretch is measured on the laid-out axes first."""
    plt = pyplot()
    fig.canvas.draw()
    for ax in fig.axes:
        if _STRETCH in ax.get_title():
            box = ax.get_window_extent()
            stretch = (np.ptp(ax.get_xlim()) / box.width) / (np.ptp(ax.get_ylim()) / box.height)
            ax.set_title(ax.get_title().replace(_STRETCH, f"{stretch:.0f}"))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def track(series: dict, gps: dict, truth: dict, path: Path) -> None:
    """Truth, each estimate and the raw GPS fixes (at the reference point)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 6), layout="constrained")
    tracks = [("truth", truth["lf_north_m"], truth["lf_east_m"], "-", dict(color="k", lw=1.2)),
              ("raw GPS fixes (at the reference point)", gps["fix_north_m"], gps["fix_east_m"], ".",
               dict(ms=3, color="0.55"))]
    tracks += [(label, est["north_m"], est["east_m"], "-", dict(lw=0.9, color=f"C{i}"))
               for i, (label, (est, _)) in enumerate(series.items())]
    if not draw_track(ax, tracks, "track"):  # a chart at equal scale: the figure takes the track's shape
        ratio = np.ptp(ax.get_xlim()) / np.ptp(ax.get_ylim())
        fig.set_size_inches(float(np.clip(6.0 * ratio + 1.5, 6.0, 10.0)), 7.0)
    fig.legend(loc="outside lower center", ncols=5, fontsize=8)
    save(fig, path)


def _robust_limit(values: list[np.ndarray]) -> float:
    finite = np.concatenate([np.abs(v[np.isfinite(v)]) for v in values])
    return 1.15 * float(np.percentile(finite, ROBUST_PERCENTILE)) if finite.size else 1.0


def errors(series: dict, gps: dict, settle_s: float, path: Path) -> dict[str, float]:
    """North, east and heading error against time with each estimate's ±2 sigma band and the raw GPS fixes'
    errors; the alignment (``settle_s`` from the first estimate) shaded, the y range that of the settled part.
    Returns each panel's y half-range (m, m, deg)."""
    plt = pyplot()
    panels = (("north", "sigma_north_m", 1.0, "m"), ("east", "sigma_east_m", 1.0, "m"),
              ("heading", "sigma_heading_rad", 180 / math.pi, "deg"))
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True, layout="constrained")
    limits = {}
    t0 = min(est["t"][0] for est, _ in series.values()) if series else gps["t"][0]
    for a, (name, sigma, scale, unit) in zip(axes, panels):
        settled = []
        for i, (label, (est, err)) in enumerate(series.items()):
            t = est["t"] - t0
            keep = t > settle_s
            band = 2 * est[sigma] * scale
            a.fill_between(t, -band, band, facecolor=(f"C{i}", 0.08), edgecolor=f"C{i}", linestyle="--", lw=0.6,
                           label=f"±2σ [{label}]")  # dashed edges keep overlapping bands apart
            a.plot(t, err[name] * scale, lw=0.7, color=f"C{i}", label=f"{label} error")
            settled += [err[name][keep] * scale, band[keep]]
        if name in gps:
            tg = gps["t"] - t0
            a.plot(tg, gps[name], ".", ms=2, color="0.45", label="raw GPS fix error")
            settled.append(gps[name][tg > settle_s])
        limits[name] = limit = _robust_limit(settled)
        a.set_ylim(-limit, limit)
        a.axvspan(0.0, settle_s, color="0.92", lw=0, zorder=0, label=f"alignment (first {settle_s:.0f} s)")
        a.axhline(0.0, color="k", lw=0.5)
        a.set_ylabel(f"{name} error [{unit}]")
        a.grid(alpha=0.3)
    axes[0].set_xlim(left=0.0)
    axes[-1].set_xlabel("time from the first estimate [s]")
    axes[0].set_title(f"estimate − truth; y range: {ROBUST_PERCENTILE:.0f}th percentile after the alignment")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=8)
    save(fig, path)
    return limits


def spectra(psd: dict, units: dict[str, tuple[float, str]], settle_s: float, path: Path) -> None:
    """Welch PSD of the north, east and heading errors per estimate, log-log, in ``units`` (scale from SI,
    unit): the zero-frequency bin (the mean, removed before the transform) is left out."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(units), figsize=(13, 4.5), layout="constrained")
    for a, (name, (scale, unit)) in zip(np.atleast_1d(axes), units.items()):
        for i, (label, spectra_of) in enumerate(psd.items()):
            if name in spectra_of:
                f, p = (np.asarray(v) for v in spectra_of[name])
                a.loglog(f[1:], p[1:] * scale**2, lw=0.8, color=f"C{i}", label=label)
        a.set_title(f"{name} error")
        a.set_xlabel("frequency [Hz] (log)")
        a.set_ylabel(f"PSD [{unit}²/Hz] (log)")
        a.grid(alpha=0.3, which="both")
    fig.suptitle(f"Welch power spectral density of the errors after the alignment (first {settle_s:.0f} s left out)")
    handles, labels = np.atleast_1d(axes)[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=8)
    save(fig, path)
