"""Error metrics of an evaluation: per-frame errors and their summary statistics.

* Position error: ``|t_ab_est - t_ab_true|`` (metres), the distance between the
  estimated and the true position of rig B's camera in rig A's frame.
* Orientation error: the angle of ``R_est R_true^T`` (radians, in ``[0, pi]``),
  :func:`markercl.geometry.rotation_distance`.

Statistics follow evo's APE summary (mean, median, rmse, std, min, max) plus
the quartiles and the 95th percentile. ``std`` is the population standard
deviation (``ddof=0``), as in evo.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from markercl.geometry import rotation_distance

__all__ = ["ErrorStats", "error_stats", "position_errors", "orientation_errors"]


@dataclass(frozen=True)
class ErrorStats:
    """Summary of one error series (same unit as the errors: metres or radians in the Python API).

    Attributes:
        n: finite errors summarised.
        mean, median, rmse, std, min, max, p25, p75, p95: their statistics (``std`` with ``ddof=0``).
    """

    n: int
    mean: float
    median: float
    rmse: float
    std: float
    min: float
    max: float
    p25: float
    p75: float
    p95: float

    def to_dict(self) -> dict:
        """The fields by name, None for NaN (JSON has no NaN)."""
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}

    def scaled(self, factor: float) -> ErrorStats:
        """The same statistics in another unit: every value times ``factor`` (e.g. 1000 for m -> mm).

        Args:
            factor: a positive unit conversion factor.

        Returns:
            The converted statistics (``n`` unchanged).
        """
        d = asdict(self)
        return ErrorStats(**{k: (v if k == "n" else v * factor) for k, v in d.items()})


def error_stats(errors: np.ndarray) -> ErrorStats:
    """Statistics of the finite values of ``errors``.

    Args:
        errors: ``(N,)`` errors; NaN and inf are left out.

    Returns:
        The statistics; NaN fields when there are no finite values.
    """
    e = np.asarray(errors, dtype=np.float64).reshape(-1)
    e = e[np.isfinite(e)]
    if e.size == 0:
        nan = math.nan
        return ErrorStats(0, nan, nan, nan, nan, nan, nan, nan, nan, nan)
    p25, med, p75, p95 = np.percentile(e, [25.0, 50.0, 75.0, 95.0])
    return ErrorStats(
        n=int(e.size),
        mean=float(e.mean()),
        median=float(med),
        rmse=float(np.sqrt(np.mean(e * e))),
        std=float(e.std()),
        min=float(e.min()),
        max=float(e.max()),
        p25=float(p25),
        p75=float(p75),
        p95=float(p95),
    )


def position_errors(t_est: np.ndarray, t_true: np.ndarray) -> np.ndarray:
    """``|t_est - t_true|`` per frame.

    Args:
        t_est, t_true: ``(N, 3)`` positions, metres.

    Returns:
        ``(N,)`` metres.
    """
    return np.linalg.norm(np.asarray(t_est, dtype=np.float64) - np.asarray(t_true, dtype=np.float64), axis=-1)


def orientation_errors(R_est: np.ndarray, R_true: np.ndarray) -> np.ndarray:
    """Angle of ``R_est R_true^T`` per frame.

    Args:
        R_est, R_true: ``(N, 3, 3)`` rotations.

    Returns:
        ``(N,)`` radians in ``[0, pi]``; NaN where either rotation is NaN.
    """
    R_est = np.asarray(R_est, dtype=np.float64)
    R_true = np.asarray(R_true, dtype=np.float64)
    ok = np.all(np.isfinite(R_est), axis=(-1, -2)) & np.all(np.isfinite(R_true), axis=(-1, -2))
    out = np.full(ok.shape, np.nan)
    if np.any(ok):
        out[ok] = rotation_distance(R_est[ok], R_true[ok])
    return out
