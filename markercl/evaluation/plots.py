"""Figures of an evaluation, like Dugas et al.'s Figs. 6-9 (matplotlib, optional).

matplotlib is imported inside :func:`save_figures` only (``pip install
markercl[plots]``); figures are drawn on ``matplotlib.figure.Figure`` objects
with the Agg canvas, never through pyplot's global state.

Units are those of ``metrics.json`` and the terminal: errors in millimetres and
degrees, positions and distances in metres, time in seconds; every axis says so.

* ``position_error_hist.png``, ``orientation_error_hist.png``: histograms with
  the mean marked (Figs. 7-8);
* ``topview_xz.png``: estimated and true positions of rig B's camera in rig A's
  frame seen from above, X (right) against Z (forward) (Figs. 6, 9);
* ``error_vs_distance.png``, ``error_vs_time.png``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from markercl.errors import NotSupportedError

if TYPE_CHECKING:
    from markercl.evaluation.pipeline import EvaluationResult

__all__ = ["save_figures", "FIGURES"]

FIGURES = (
    "position_error_hist.png",
    "orientation_error_hist.png",
    "topview_xz.png",
    "error_vs_distance.png",
    "error_vs_time.png",
)


def _bins(n: int) -> int:
    return int(min(60, max(8, round(math.sqrt(max(n, 1)) * 1.5))))


def save_figures(result: EvaluationResult, out_dir: str | os.PathLike, dpi: int = 120) -> list[Path]:
    """Draw the figures of an :class:`~markercl.evaluation.pipeline.EvaluationResult` into ``out_dir``.

    Orientation figures are skipped when the evaluation has no orientation errors.

    Args:
        result: the evaluation.
        out_dir: the folder (created if needed).
        dpi: resolution of the PNG files.

    Returns:
        The files written.

    Raises:
        NotSupportedError: matplotlib is not installed.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise NotSupportedError(
            "the figures need matplotlib: pip install 'markercl[plots]' (or pass --no-plots)"
        ) from None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    e_pos_mm = np.asarray(result.position_error_m) * 1e3
    e_rot_deg = np.degrees(np.asarray(result.orientation_error_rad))
    has_rot = result.orientation.n > 0
    inl = np.asarray(result.inlier, dtype=bool)
    title_tail = f"{result.alignment.method} alignment, {result.n_frames} frames"

    def save(fig, name):
        FigureCanvasAgg(fig)
        p = out / name
        tmp = out / f".{name}.tmp.png"
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, p)
        written.append(p)

    # histograms (Figs. 7-8)
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ax.hist(e_pos_mm, bins=_bins(e_pos_mm.size), color="#4477aa", edgecolor="white")
    m_mm = result.position.mean * 1e3
    ax.axvline(m_mm, color="#cc3311", lw=1.5, label=f"mean {m_mm:.3g} mm")
    ax.set_xlabel("position error [mm]")
    ax.set_ylabel("frames")
    ax.set_title(f"Position error ({title_tail})")
    ax.legend()
    save(fig, "position_error_hist.png")
    if has_rot:
        fig = Figure(figsize=(6.0, 4.0), layout="constrained")
        ax = fig.add_subplot()
        ok = np.isfinite(e_rot_deg)
        ax.hist(e_rot_deg[ok], bins=_bins(int(ok.sum())), color="#228833", edgecolor="white")
        m = math.degrees(result.orientation.mean)
        ax.axvline(m, color="#cc3311", lw=1.5, label=f"mean {m:.3g} deg")
        ax.set_xlabel("orientation error [deg]")
        ax.set_ylabel("frames")
        ax.set_title(f"Orientation error ({title_tail})")
        ax.legend()
        save(fig, "orientation_error_hist.png")

    # top view X-Z in rig A's frame (Figs. 6, 9)
    fig = Figure(figsize=(6.0, 6.0), layout="constrained")
    ax = fig.add_subplot()
    tr = np.asarray(result.track_t_ab)
    if tr.shape[0]:
        ax.plot(tr[:, 0], tr[:, 2], color="0.75", lw=0.8, label="mocap path (aligned)", zorder=1)
    tt, te = np.asarray(result.t_true), np.asarray(result.t_est)
    ax.scatter(tt[:, 0], tt[:, 2], s=14, facecolors="none", edgecolors="#4477aa", label="true", zorder=2)
    ax.scatter(te[inl, 0], te[inl, 2], s=10, color="#cc3311", label="estimated", zorder=3)
    if np.any(~inl):
        ax.scatter(
            te[~inl, 0], te[~inl, 2], s=18, marker="x", color="#aa3377", label="estimated (alignment outlier)", zorder=3
        )
    ax.plot(0.0, 0.0, marker="^", color="k", ms=9, ls="none", label="rig A camera")
    ax.set_xlabel("X in rig A [m] (right)")
    ax.set_ylabel("Z in rig A [m] (forward)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.set_title("Top view: rig B's camera in rig A's frame")
    ax.legend(loc="best", fontsize="small")
    save(fig, "topview_xz.png")

    # error against distance and against time
    for name, x, xlabel in (
        ("error_vs_distance.png", np.asarray(result.distance_m), "distance between cameras [m]"),
        ("error_vs_time.png", _times(result), "time [s] (mocap clock)"),
    ):
        fig = Figure(figsize=(7.0, 5.0 if has_rot else 3.2), layout="constrained")
        axes = fig.subplots(2 if has_rot else 1, 1, sharex=True, squeeze=False)[:, 0]
        axes[0].scatter(x, e_pos_mm, s=8, color="#4477aa")
        axes[0].set_ylabel("position error [mm]")
        axes[0].grid(True, lw=0.3)
        if has_rot:
            axes[1].scatter(x, e_rot_deg, s=8, color="#228833")
            axes[1].set_ylabel("orientation error [deg]")
            axes[1].grid(True, lw=0.3)
        axes[-1].set_xlabel(xlabel)
        axes[0].set_title(f"Errors against {'distance' if 'distance' in name else 'time'} ({title_tail})")
        save(fig, name)
    return written


def _times(result: EvaluationResult) -> np.ndarray:
    t = np.asarray(result.mocap_time_s, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        t = np.arange(result.n_frames, dtype=np.float64)
    return t
