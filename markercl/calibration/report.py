"""The calibration report: errors, outliers, uncertainties, coverage, warnings.

Everything here is computed from a :class:`~markercl.calibration.fit.CameraFit`
and the detections; nothing is re-fitted. The thresholds of the warnings are
module constants, documented in ``docs/calibrate.md``:

* views: fewer than :data:`RECOMMENDED_VIEWS` usable views;
* coverage: the image is divided into :data:`GRID_COLS` columns of square-ish
  cells; fewer than :data:`MIN_COVERAGE` of all cells or
  :data:`MIN_BORDER_COVERAGE` of the outer ring of cells holding a corner,
  or no corner farther from the image centre than :data:`MIN_RADIAL_REACH`
  of the half-diagonal (the distortion is then extrapolated into the
  corners of the image);
* tilt: fewer than :data:`MIN_TILTED_VIEWS` views with the board tilted by
  :data:`TILT_DEG` or more from facing the camera (the focal length is then
  poorly separated from the distance);
* uncertainty: a focal length or principal point coordinate whose standard
  deviation exceeds :data:`MAX_REL_STD` of itself (focal) or of the image
  size (principal point);
* error: an RMS reprojection error above :data:`MAX_RMS_PX`;
* model: a fitted distortion that folds back inside the image (pixels there
  have no ray);
* outliers: images whose RMS error exceeds ``max(OUTLIER_FACTOR * median,
  median + OUTLIER_MADS * 1.4826 * MAD)`` over the used images;
* rejected corners: more than :data:`MAX_REJECTED_FRACTION` of the corners
  were left out as corner outliers (error above ``max(CORNER_OUTLIER_FACTOR
  * median, CORNER_OUTLIER_MIN_PX)``; for Gaussian corner noise 5 medians is
  about 6 sigma, so good corners are practically never dropped).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markercl.calibration.boards import Board
from markercl.calibration.detect import BoardDetection
from markercl.calibration.fit import CameraFit
from markercl.camera import Camera
from markercl.io.files import atomic_write_bytes

__all__ = [
    "CalibrationReport",
    "Coverage",
    "ImageResult",
    "compute_coverage",
    "coverage_image",
    "find_outliers",
    "format_report",
    "write_coverage_png",
    "CORNER_OUTLIER_FACTOR",
    "CORNER_OUTLIER_MIN_PX",
    "CORNER_REJECTION_ROUNDS",
    "GRID_COLS",
    "MAX_BORDER_STD_PX",
    "MAX_REJECTED_FRACTION",
    "MAX_REL_STD",
    "MAX_RMS_PX",
    "MIN_BORDER_COVERAGE",
    "MIN_COVERAGE",
    "MIN_KEPT_CORNER_FRACTION",
    "MIN_TILTED_VIEWS",
    "OUTLIER_FACTOR",
    "OUTLIER_MADS",
    "RECOMMENDED_VIEWS",
    "TILT_DEG",
]

RECOMMENDED_VIEWS = 10
GRID_COLS = 8
MIN_COVERAGE = 0.6
MIN_BORDER_COVERAGE = 0.5
TILT_DEG = 15.0
MIN_TILTED_VIEWS = 3
MAX_REL_STD = 0.005
MAX_RMS_PX = 1.0
MAX_BORDER_STD_PX = 0.5
OUTLIER_FACTOR = 2.0
OUTLIER_MADS = 3.0
CORNER_OUTLIER_FACTOR = 5.0
CORNER_OUTLIER_MIN_PX = 0.5
CORNER_REJECTION_ROUNDS = 5
MIN_KEPT_CORNER_FRACTION = 0.5
MAX_REJECTED_FRACTION = 0.01

# statuses of an input image
USED, OUTLIER_DROPPED = "used", "dropped_outlier"
NOT_FOUND, TOO_FEW, UNREADABLE, WRONG_SIZE = "not_found", "too_few_corners", "unreadable", "wrong_size"


@dataclass(frozen=True)
class ImageResult:
    """What happened to one input image.

    Attributes:
        path: the image, as given.
        status: ``"used"``, ``"dropped_outlier"`` (used, found an outlier,
            left out of the final fit with ``drop_outliers``), ``"not_found"``,
            ``"too_few_corners"``, ``"unreadable"``, ``"wrong_size"``.
        reason: why it was not used (empty when used).
        detection: the corners found (``None`` when not read).
        rms_px, max_px: reprojection error of its corners (used and dropped images).
        outlier: its error is an outlier among the used images.
        tilt_deg: angle between the board normal and the line of sight to the board centre.
        distance_m: distance from the camera to the board's centre.
        rejected_ids: ids of the corners left out as corner outliers.
    """

    path: str
    status: str
    reason: str = ""
    detection: BoardDetection | None = None
    rms_px: float = float("nan")
    max_px: float = float("nan")
    outlier: bool = False
    tilt_deg: float = float("nan")
    distance_m: float = float("nan")
    rejected_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))

    @property
    def name(self) -> str:
        """The image's file name (without its folder)."""
        return Path(self.path).name

    @property
    def n_corners(self) -> int:
        """Corners used (detected minus rejected)."""
        return 0 if self.detection is None else int(len(self.detection.corner_ids)) - int(len(self.rejected_ids))


@dataclass(frozen=True)
class Coverage:
    """Where in the image the used corners lie.

    Attributes:
        counts: ``(rows, cols)`` corners per cell.
        cell_px: ``(width, height)`` of a cell, pixels.
        fraction: share of cells with at least one corner.
        border_fraction: the same over the outer ring of cells.
        radial_reach: distance of the farthest corner from the image centre,
            as a fraction of the half-diagonal.
    """

    counts: np.ndarray
    cell_px: tuple[float, float]
    fraction: float
    border_fraction: float
    radial_reach: float


def compute_coverage(uv_px: list[np.ndarray], image_size: tuple[int, int], grid_cols: int = GRID_COLS) -> Coverage:
    """Coverage of a ``(width, height)`` image by the corners ``uv_px`` (per view ``(N_v, 2)``)."""
    w, h = image_size
    gc = int(grid_cols)
    gr = max(1, int(round(gc * h / w)))
    counts = np.zeros((gr, gc), dtype=np.int64)
    uv = np.concatenate([np.asarray(u, dtype=np.float64).reshape(-1, 2) for u in uv_px]) if uv_px else np.zeros((0, 2))
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if uv.size:
        ci = np.clip(((uv[:, 0] + 0.5) / w * gc).astype(int), 0, gc - 1)
        ri = np.clip(((uv[:, 1] + 0.5) / h * gr).astype(int), 0, gr - 1)
        np.add.at(counts, (ri, ci), 1)
    covered = counts > 0
    ring = np.ones_like(covered)
    if gr > 2 and gc > 2:
        ring[1:-1, 1:-1] = False
    centre = np.array([(w - 1) / 2, (h - 1) / 2])
    half_diag = 0.5 * np.hypot(w, h)
    reach = float(np.max(np.linalg.norm(uv - centre, axis=1)) / half_diag) if uv.size else 0.0
    counts.setflags(write=False)
    return Coverage(
        counts=counts,
        cell_px=(w / gc, h / gr),
        fraction=float(covered.mean()),
        border_fraction=float(covered[ring].mean()),
        radial_reach=reach,
    )


def find_outliers(view_rms_px: np.ndarray) -> np.ndarray:
    """Boolean mask of outlier views by their RMS errors (rule in the module docstring)."""
    e = np.asarray(view_rms_px, dtype=np.float64)
    if e.size < 3:
        return np.zeros(e.shape, dtype=bool)
    med = float(np.median(e))
    mad = float(np.median(np.abs(e - med))) * 1.4826
    return e > max(OUTLIER_FACTOR * med, med + OUTLIER_MADS * mad)


@dataclass(frozen=True)
class CalibrationReport:
    """Everything ``markercl calibrate`` found out.

    Attributes:
        camera: the calibrated camera (what gets saved).
        board: the board.
        image_size: ``(width, height)``.
        fit: the final fit (its views are the ``used`` images, in order).
        images: one :class:`ImageResult` per input, in input order.
        coverage: coverage of the image by the corners of the used images.
        border_std_px: largest 1-sigma uncertainty of the projection along the
            image border (NaN where the fitted model has no rays there).
        warnings: what makes this calibration less trustworthy, one line each.
        status: ``"ok"`` or ``"warnings"``.
    """

    camera: Camera
    board: Board
    image_size: tuple[int, int]
    fit: CameraFit
    images: tuple[ImageResult, ...]
    coverage: Coverage
    border_std_px: float = float("nan")
    warnings: tuple[str, ...] = field(default_factory=tuple)
    status: str = "ok"

    @property
    def rms_px(self) -> float:
        """The RMS reprojection error of the fit over the used views, pixels."""
        return self.fit.rms_px

    @property
    def used(self) -> tuple[ImageResult, ...]:
        """The images whose views went into the fit."""
        return tuple(r for r in self.images if r.status == USED)

    @property
    def skipped(self) -> tuple[ImageResult, ...]:
        """The images not in the final fit (not found, too few corners, unreadable, wrong size, dropped)."""
        return tuple(r for r in self.images if r.status not in (USED,))

    @property
    def outliers(self) -> tuple[ImageResult, ...]:
        """The images whose reprojection error is an outlier among the used images (dropped or not)."""
        return tuple(r for r in self.images if r.outlier)

    def to_dict(self) -> dict:
        """Plain types only (for YAML/JSON)."""
        cam = self.camera
        return {
            "status": self.status,
            "model": cam.model,
            "image_size": list(self.image_size),
            "board": self.board.to_dict(),
            "K": [[float(v) for v in row] for row in cam.K],
            "dist": [float(v) for v in cam.dist],
            "parameters": {
                n: {"value": float(v), "std": float(s)}
                for n, v, s in zip(self.fit.param_names, self.fit.params, self.fit.std)
            },
            "rms_px": float(self.fit.rms_px),
            "sigma_px": float(self.fit.sigma_px),
            "views_used": len(self.used),
            "corners_used": int(sum(r.n_corners for r in self.used)),
            "coverage": {
                "grid": [int(self.coverage.counts.shape[1]), int(self.coverage.counts.shape[0])],
                "fraction": self.coverage.fraction,
                "border_fraction": self.coverage.border_fraction,
                "radial_reach": self.coverage.radial_reach,
            },
            "border_std_px": float(self.border_std_px),
            "images": [
                {
                    "path": r.path,
                    "status": r.status,
                    **({"reason": r.reason} if r.reason else {}),
                    **(
                        {
                            "corners": r.n_corners,
                            "rms_px": float(r.rms_px),
                            "max_px": float(r.max_px),
                            "outlier": bool(r.outlier),
                            "rejected_corners": [int(i) for i in r.rejected_ids],
                            "tilt_deg": float(r.tilt_deg),
                            "distance_m": float(r.distance_m),
                        }
                        if np.isfinite(r.rms_px)
                        else {}
                    ),
                }
                for r in self.images
            ],
            "warnings": list(self.warnings),
        }


# --------------------------------------------------------------- formatting
def _fmt_param(name: str, value: float, std: float) -> str:
    if name in ("fx", "fy", "cx", "cy"):
        s = f"{std:.3f}" if np.isfinite(std) else "undetermined"
        return f"{name:>3} = {value:10.3f} +- {s}"
    s = f"{std:.2e}" if np.isfinite(std) else "undetermined"
    return f"{name:>3} = {value: .6f} +- {s}"


def format_report(report: CalibrationReport) -> str:
    """The report as text, for the terminal."""
    cam, fit, cov = report.camera, report.fit, report.coverage
    w, h = report.image_size
    n_in = len(report.images)
    lines = [f"{cam.model} camera {w}x{h} from {len(report.used)} of {n_in} images; board: {report.board.describe()}"]
    lines.append("intrinsics (+- one standard deviation):")
    for n, v, s in zip(fit.param_names, fit.params, fit.std):
        lines.append("  " + _fmt_param(n, v, s))
    vr = np.array([r.rms_px for r in report.used])
    lines.append(
        f"RMS reprojection error {fit.rms_px:.4f} px over {sum(r.n_corners for r in report.used)} corners "
        f"(per image: median {np.median(vr):.4f}, max {vr.max():.4f} px)"
    )
    lines.append("per image:")
    width = max(len(r.name) for r in report.images)
    for r in report.images:
        if np.isfinite(r.rms_px):
            tag = f"  ({len(r.rejected_ids)} corners rejected)" if len(r.rejected_ids) else ""
            tag += "  OUTLIER" if r.outlier else ""
            if r.status == OUTLIER_DROPPED:
                tag += ", dropped"
            pose = f"  tilt {r.tilt_deg:4.1f} deg  at {r.distance_m:.3f} m" if np.isfinite(r.tilt_deg) else ""
            lines.append(
                f"  {r.name:<{width}}  {r.n_corners:4d} corners  rms {r.rms_px:.4f} px  "
                f"max {r.max_px:.3f} px{pose}{tag}"
            )
    skipped = [r for r in report.images if r.status != USED and not np.isfinite(r.rms_px)]
    if skipped:
        lines.append(f"not used ({len(skipped)}):")
        for r in skipped:
            lines.append(f"  {r.name:<{width}}  {r.status}: {r.reason}")
    gr, gc = cov.counts.shape
    lines.append(
        f"coverage: corners in {cov.fraction:.0%} of {gc}x{gr} cells, {cov.border_fraction:.0%} of the "
        f"border cells; reach {cov.radial_reach:.2f} of the half-diagonal; projection uncertainty "
        f"along the image border up to {report.border_std_px:.2f} px (1 sigma)"
    )
    if report.warnings:
        lines.append("warnings:")
        lines.extend(f"  - {wn}" for wn in report.warnings)
    else:
        lines.append("no warnings")
    return "\n".join(lines)


# ------------------------------------------------------------------ heat map
def coverage_image(report: CalibrationReport, max_width: int = 960) -> np.ndarray:
    """The coverage heat map as a BGR ``(H, W, 3)`` uint8 image (drawn with OpenCV).

    Each grid cell is coloured by the number of corners in it (viridis, log
    scale; empty cells dark red) over the corners of the used images; the
    corners are white dots, those of outlier images and rejected corners
    red; a title line gives the numbers. Counts are of used corners only.
    """
    import cv2

    w, h = report.image_size
    scale = min(1.0, max_width / w)
    W, H = max(1, int(round(w * scale))), max(1, int(round(h * scale)))
    counts = report.coverage.counts
    gr, gc = counts.shape
    vmax = max(1, int(counts.max()))
    level = np.where(counts > 0, 40 + 215 * np.log1p(counts) / np.log1p(vmax), 0).astype(np.uint8)
    cells = cv2.applyColorMap(level, cv2.COLORMAP_VIRIDIS)
    cells[counts == 0] = (20, 20, 90)
    canvas = cv2.resize(cells, (W, H), interpolation=cv2.INTER_NEAREST)
    for k in range(1, gc):
        x = int(round(k * W / gc))
        cv2.line(canvas, (x, 0), (x, H - 1), (90, 90, 90), 1)
    for k in range(1, gr):
        y = int(round(k * H / gr))
        cv2.line(canvas, (0, y), (W - 1, y), (90, 90, 90), 1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for i in range(gr):
        for j in range(gc):
            org = (int(j * W / gc) + 4, int(i * H / gr) + 16)
            cv2.putText(canvas, str(int(counts[i, j])), org, font, 0.45, (255, 255, 255), 1, cv2.LINE_AA)

    def dot(u, v, colour):
        cv2.circle(
            canvas,
            (int(round((u + 0.5) * scale - 0.5)), int(round((v + 0.5) * scale - 0.5))),
            1,
            colour,
            -1,
            cv2.LINE_AA,
        )

    for r in report.images:
        if r.detection is None or r.status not in (USED, OUTLIER_DROPPED):
            continue
        rejected = np.isin(r.detection.corner_ids, r.rejected_ids)
        colour = (40, 40, 255) if r.outlier else (255, 255, 255)
        for (u, v), rej in zip(r.detection.uv_px, rejected):
            dot(u, v, (40, 40, 255) if rej else colour)
    cov = report.coverage
    title = (
        f"{len(report.used)} views, {sum(r.n_corners for r in report.used)} corners | cells covered "
        f"{cov.fraction:.0%}, border {cov.border_fraction:.0%}, reach {cov.radial_reach:.2f} | "
        f"RMS {report.fit.rms_px:.3f} px"
    )
    bar = np.full((24, W, 3), 255, dtype=np.uint8)
    cv2.putText(bar, title, (4, 17), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([bar, canvas], axis=0)


def write_coverage_png(report: CalibrationReport, path: str | os.PathLike) -> Path:
    """Write :func:`coverage_image` to ``path`` (PNG, atomically)."""
    import cv2

    ok, buf = cv2.imencode(".png", coverage_image(report))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return atomic_write_bytes(path, buf.tobytes())
