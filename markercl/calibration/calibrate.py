"""The whole calibration: images in, calibrated camera and report out.

:func:`calibrate_images` is what ``markercl calibrate`` runs: it expands and
reads the images, finds the board in each (:mod:`.detect`), fits the camera
(:mod:`.fit`), names the outlier images, optionally fits again without them,
and assesses the result (:mod:`.report`). :func:`calibrate_detections` does
the same from corners found elsewhere.

Images that cannot be used (missing, undecodable, another size, board not
found) are listed in the report with the reason; only too few usable views
is an error (:class:`NotEnoughViewsError`).
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from markercl.calibration import report as rp
from markercl.calibration.boards import Board
from markercl.calibration.detect import MIN_CORNERS, BoardDetection, detect_board
from markercl.calibration.fit import FitError, fit_camera, projection_std_px
from markercl.calibration.images import collect_images, read_gray
from markercl.calibration.report import CalibrationReport, ImageResult, compute_coverage, find_outliers

__all__ = ["MIN_VIEWS", "NotEnoughViewsError", "calibrate_detections", "calibrate_images"]

MIN_VIEWS = 3


class BoardSizeError(FitError):
    """``--cols``/``--rows`` do not match the board: views show it has more inner corners."""

    def __init__(self, board: Board, views: Sequence[ImageResult]):
        sizes = [r.detection.board_size for r in views if r.detection is not None and r.detection.board_size]
        c, r = max(s[0] for s in sizes), max(s[1] for s in sizes)
        self.views = tuple(views)
        self.seen = (c, r)
        super().__init__(
            f"--cols {board.cols} --rows {board.rows} do not match the board: {len(views)} view"
            f"{'s' if len(views) != 1 else ''} ({Path(views[0].path).name}"
            f"{', ...' if len(views) > 1 else ''}) {'show' if len(views) > 1 else 'shows'} it has at least "
            f"{c}x{r} inner corners, and a "
            f"{board.cols}x{board.rows} pattern found inside it would calibrate with the wrong corners. "
            f"--cols/--rows count INNER corners (a board of {c + 1}x{r + 1} squares has {c}x{r}): "
            f"try --cols {c} --rows {r}"
        )


class NotEnoughViewsError(FitError):
    """Fewer usable views than needed; :attr:`images` says what happened to each input."""

    def __init__(self, images: Sequence[ImageResult], needed: int):
        self.images = tuple(images)
        self.needed = needed
        used = [r for r in self.images if r.status == rp.USED]
        bad = [r for r in self.images if r.status != rp.USED]
        if not self.images:
            msg = "no images to calibrate from"
        else:
            msg = f"only {len(used)} usable views of {len(self.images)} images; at least {needed} are needed"
            shown = "; ".join(f"{r.name}: {r.reason}" for r in bad[:5])
            if shown:
                msg += f" ({shown}{'; ...' if len(bad) > 5 else ''})"
            if bad and all(r.status == rp.NOT_FOUND for r in bad) and len(used) < needed:
                msg += (
                    "; is the board size right? --cols/--rows count INNER corners along a row and a column "
                    "(a board of 10x7 squares is --cols 9 --rows 6)"
                )
        super().__init__(msg)


def calibrate_images(
    images: Iterable[str | os.PathLike],
    board: Board,
    *,
    model: str = "radtan",
    n_coeffs: int | None = None,
    detector: str = "auto",
    min_views: int = MIN_VIEWS,
    drop_outliers: bool = False,
    reject_corners: bool = True,
    name: str = "",
    on_image: Callable[[int, int, ImageResult], None] | None = None,
) -> CalibrationReport:
    """Calibrate a camera from images of a board.

    Args:
        images: image files, folders of images, or glob patterns.
        board: the board (``cols``/``rows`` count inner corners, see :mod:`.boards`).
        model: ``"radtan"`` or ``"fisheye"``.
        n_coeffs: radtan distortion coefficients, 4, 5 (default) or 8.
        detector: checkerboard detector, ``"auto"``, ``"sb"`` or ``"classic"``.
        min_views: fewest usable views to attempt a calibration.
        drop_outliers: fit again without the outlier images (once).
        reject_corners: drop single corners far off the fit (more than
            ``CORNER_OUTLIER_FACTOR`` times the median error and
            ``CORNER_OUTLIER_MIN_PX``) and fit again, up to
            ``CORNER_REJECTION_ROUNDS`` times; a view that loses more than half
            its corners, or keeps fewer than six, is left out.
        name: the camera's name.
        on_image: called as ``on_image(k, n, result)`` after each image is read
            and searched (progress reporting).

    Returns:
        The :class:`~markercl.calibration.report.CalibrationReport`.

    Raises:
        NotEnoughViewsError: fewer than ``min_views`` images with the board.
        FitError: OpenCV could not calibrate from the views.
    """
    paths, problems = collect_images(images)
    results: list[ImageResult] = [ImageResult(arg, rp.UNREADABLE, reason) for arg, reason in problems]
    sizes: list[tuple[int, int] | None] = [None] * len(results)
    n = len(paths)
    for k, p in enumerate(paths):
        gray, reason = read_gray(p)
        if gray is None:
            res = ImageResult(str(p), rp.UNREADABLE, reason)
            size = None
        else:
            det = detect_board(gray, board, detector)
            size = (int(gray.shape[1]), int(gray.shape[0]))
            status = rp.USED if det.ok else (rp.TOO_FEW if det.status == "too_few_corners" else rp.NOT_FOUND)
            res = ImageResult(str(p), status, det.reason, det)
        results.append(res)
        sizes.append(size)
        if on_image is not None:
            on_image(k, n, res)
    larger = [r for r in results if r.detection is not None and r.detection.status == "larger_board"]
    if larger:
        raise BoardSizeError(board, larger)
    readable = [s for s in sizes if s is not None]
    if not readable:
        raise NotEnoughViewsError(results, min_views)
    counts = Counter(readable)
    top = max(counts.values())
    image_size = next(s for s in readable if counts[s] == top)  # the most common size, first seen on ties
    for k, (res, size) in enumerate(zip(results, sizes)):
        if size is not None and size != image_size:
            results[k] = ImageResult(
                res.path,
                rp.WRONG_SIZE,
                f"size {size[0]}x{size[1]} differs from the {image_size[0]}x{image_size[1]} of the other images",
            )
    return _calibrate(
        results,
        board,
        image_size,
        model=model,
        n_coeffs=n_coeffs,
        min_views=min_views,
        drop_outliers=drop_outliers,
        reject_corners=reject_corners,
        name=name,
    )


def calibrate_detections(
    detections: Sequence[tuple[str, BoardDetection]],
    board: Board,
    image_size: tuple[int, int],
    *,
    model: str = "radtan",
    n_coeffs: int | None = None,
    min_views: int = MIN_VIEWS,
    drop_outliers: bool = False,
    reject_corners: bool = True,
    name: str = "",
) -> CalibrationReport:
    """:func:`calibrate_images` from corners already found: ``(label, detection)`` per image."""
    results = []
    for label, det in detections:
        status = rp.USED if det.ok else (rp.TOO_FEW if det.status == "too_few_corners" else rp.NOT_FOUND)
        results.append(ImageResult(str(label), status, det.reason, det))
    return _calibrate(
        results,
        board,
        (int(image_size[0]), int(image_size[1])),
        model=model,
        n_coeffs=n_coeffs,
        min_views=min_views,
        drop_outliers=drop_outliers,
        reject_corners=reject_corners,
        name=name,
    )


def _calibrate(
    results: list[ImageResult],
    board: Board,
    image_size: tuple[int, int],
    *,
    model: str,
    n_coeffs: int | None,
    min_views: int,
    drop_outliers: bool,
    reject_corners: bool,
    name: str,
) -> CalibrationReport:
    if min_views < 1:
        raise ValueError("min_views must be at least 1")
    n_coeffs = 5 if n_coeffs is None else int(n_coeffs)
    used = [k for k, r in enumerate(results) if r.status == rp.USED]
    if len(used) < min_views:
        raise NotEnoughViewsError(results, min_views)
    keep = {k: np.ones(len(results[k].detection.corner_ids), dtype=bool) for k in used}

    def fit(indices):
        objs = [board.object_points[results[k].detection.corner_ids[keep[k]]] for k in indices]
        uvs = [results[k].detection.uv_px[keep[k]] for k in indices]
        return fit_camera(objs, uvs, image_size, model=model, n_coeffs=n_coeffs, name=name)

    def reject(current, indices):
        """Drop corners far off the fit; True when something was dropped."""
        norms = [np.linalg.norm(r, axis=1) for r in current.residuals_px]
        thr = max(rp.CORNER_OUTLIER_FACTOR * float(np.median(np.concatenate(norms))), rp.CORNER_OUTLIER_MIN_PX)
        changed = False
        for k, e in zip(indices, norms):
            # only the worst of a view per round: a few wrong corners pull the view's pose and inflate
            # the errors of its good corners until the next fit
            bad = (e > thr) & (e >= 0.5 * e.max())
            if np.any(bad):
                keep[k][np.flatnonzero(keep[k])[bad]] = False
                changed = True
        return changed

    # corner outliers: fit, drop corners far off, fit again (a few rounds)
    dropped: dict[int, str] = {}
    current_idx = list(used)
    current = fit(current_idx)
    for _ in range(rp.CORNER_REJECTION_ROUNDS if reject_corners else 0):
        if not reject(current, current_idx):
            break
        for k in current_idx:
            if keep[k].mean() < rp.MIN_KEPT_CORNER_FRACTION or keep[k].sum() < MIN_CORNERS:
                dropped[k] = (
                    f"{int((~keep[k]).sum())} of {keep[k].size} corners far off the fit: "
                    f"the corners are wrong or the board is bent; left out"
                )
        current_idx = [k for k in current_idx if k not in dropped]
        if len(current_idx) < min_views:
            break
        current = fit(current_idx)
    if len(current_idx) < min_views:
        final_results = [
            ImageResult(r.path, rp.OUTLIER_DROPPED, dropped[k], r.detection, outlier=True) if k in dropped else r
            for k, r in enumerate(results)
        ]
        raise NotEnoughViewsError(final_results, min_views)

    # outlier views
    out_mask = find_outliers(current.view_rms_px)
    first_errors = {k: _errors(r) for k, r in zip(current_idx, current.residuals_px)}
    outlier_set = {k for k, m in zip(current_idx, out_mask) if m}
    final, final_idx = current, current_idx
    if drop_outliers and outlier_set and len(current_idx) - len(outlier_set) >= min_views:
        for k in outlier_set:
            dropped[k] = "reprojection error outlier, left out of the final fit"
        final_idx = [k for k in current_idx if k not in outlier_set]
        final = fit(final_idx)

    per_view = {}
    for v, k in enumerate(final_idx):
        ids = results[k].detection.corner_ids[keep[k]]
        centre_b = board.object_points[ids].mean(axis=0)
        c = final.R_cb[v] @ centre_b + final.t_cb[v]
        n_c = final.R_cb[v][:, 2]
        tilt = float(np.degrees(np.arccos(np.clip(abs(n_c @ c) / np.linalg.norm(c), 0.0, 1.0))))
        rms, mx = _errors(final.residuals_px[v])
        per_view[k] = dict(rms_px=rms, max_px=mx, tilt_deg=tilt, distance_m=float(np.linalg.norm(c)))
    final_results = []
    for k, r in enumerate(results):
        rejected = np.asarray(r.detection.corner_ids[~keep[k]]) if k in keep else np.zeros(0, dtype=np.intp)
        if k in per_view:
            r = ImageResult(
                r.path, rp.USED, "", r.detection, outlier=k in outlier_set, rejected_ids=rejected, **per_view[k]
            )
        elif k in dropped:
            rms, mx = first_errors.get(k, (float("nan"), float("nan")))
            r = ImageResult(
                r.path,
                rp.OUTLIER_DROPPED,
                dropped[k],
                r.detection,
                rms_px=rms,
                max_px=mx,
                outlier=True,
                rejected_ids=rejected,
            )
        final_results.append(r)
    coverage = compute_coverage([results[k].detection.uv_px[keep[k]] for k in final_idx], image_size)
    border_rays = final.camera.rays_from_pixels(_border_pixels(image_size))
    border_std = projection_std_px(final, border_rays)
    finite = border_std[np.isfinite(border_std)]
    border_std_px = float(finite.max()) if finite.size else float("nan")
    warnings = _warnings(final, final_results, coverage, image_size, board, border_rays, border_std_px)
    return CalibrationReport(
        camera=final.camera,
        board=board,
        image_size=image_size,
        fit=final,
        images=tuple(final_results),
        coverage=coverage,
        border_std_px=border_std_px,
        warnings=tuple(warnings),
        status="warnings" if warnings else "ok",
    )


def _errors(residuals_px: np.ndarray) -> tuple[float, float]:
    e = np.linalg.norm(residuals_px, axis=1)
    return float(np.sqrt(np.mean(e * e))), float(e.max())


def _border_pixels(image_size: tuple[int, int], n: int = 100) -> np.ndarray:
    w, h = image_size
    t = np.linspace(0.0, 1.0, n)
    u = -0.5 + t * w
    v = -0.5 + t * h
    return np.concatenate(
        [
            np.stack([u, np.full(n, -0.5)], 1),
            np.stack([u, np.full(n, h - 0.5)], 1),
            np.stack([np.full(n, -0.5), v], 1),
            np.stack([np.full(n, w - 0.5), v], 1),
        ]
    )


def _warnings(fit, results, coverage, image_size, board, border_rays, border_std_px) -> list[str]:
    out = []
    used = [r for r in results if r.status == rp.USED]
    if len(used) < rp.RECOMMENDED_VIEWS:
        out.append(f"only {len(used)} usable views; {rp.RECOMMENDED_VIEWS} or more are recommended")
    gr, gc = coverage.counts.shape
    if coverage.fraction < rp.MIN_COVERAGE:
        out.append(
            f"the corners cover only {coverage.fraction:.0%} of the {gc}x{gr} image cells "
            f"(want {rp.MIN_COVERAGE:.0%}): show the board in the empty cells of the heat map"
        )
    if coverage.border_fraction < rp.MIN_BORDER_COVERAGE:
        out.append(
            f"the corners reach only {coverage.border_fraction:.0%} of the border cells "
            f"(want {rp.MIN_BORDER_COVERAGE:.0%}): the distortion near the image edges is extrapolated; "
            f"hold the board near the edges and corners"
        )
    if np.isfinite(border_std_px) and border_std_px > rp.MAX_BORDER_STD_PX:
        out.append(
            f"near the image border the calibration is uncertain by up to {border_std_px:.2f} px (1 sigma, "
            f"want below {rp.MAX_BORDER_STD_PX:g} px): the corners reach only {coverage.radial_reach:.2f} of "
            f"the half-diagonal; add views with the board close to the image corners"
        )
    tilted = sum(1 for r in used if r.tilt_deg >= rp.TILT_DEG)
    if tilted < rp.MIN_TILTED_VIEWS:
        out.append(
            f"only {tilted} views with the board tilted by {rp.TILT_DEG:g} deg or more (want "
            f"{rp.MIN_TILTED_VIEWS}): the focal length is poorly separated from the distance; tilt the board"
        )
    w, h = image_size
    scale = {"fx": fit.camera.fx, "fy": fit.camera.fy, "cx": w, "cy": h}
    for name in ("fx", "fy", "cx", "cy"):
        s = fit.std_by_name[name]
        if not np.isfinite(s):
            out.append(f"{name} is not determined by these views (singular normal equations)")
        elif s > rp.MAX_REL_STD * scale[name]:
            what = "of its value" if name.startswith("f") else ("of the width" if name == "cx" else "of the height")
            out.append(
                f"{name} is poorly determined: standard deviation {s:.2f} px is {s / scale[name]:.2%} "
                f"{what} (want below {rp.MAX_REL_STD:.1%})"
            )
    if not fit.determined and all(np.isfinite(fit.std_by_name[n]) for n in ("fx", "fy", "cx", "cy")):
        bad = [n for n, s in zip(fit.param_names, fit.std) if not np.isfinite(s)]
        out.append(f"{', '.join(bad)} not determined by these views")
    if fit.rms_px > rp.MAX_RMS_PX:
        out.append(
            f"RMS reprojection error {fit.rms_px:.2f} px is above {rp.MAX_RMS_PX:g} px: check the board "
            f"(--cols/--rows count inner corners), blurred or bent-board images, or the lens model"
        )
    n_rej = sum(len(r.rejected_ids) for r in used)
    n_all = sum(r.n_corners + len(r.rejected_ids) for r in used)
    if n_rej > rp.MAX_REJECTED_FRACTION * max(n_all, 1):
        per = ", ".join(f"{r.name} ({len(r.rejected_ids)})" for r in used if len(r.rejected_ids))
        out.append(f"{n_rej} of {n_all} corners were far off the fit and left out: {per}")
    gone = [r for r in results if r.status == rp.OUTLIER_DROPPED]
    if gone:
        out.append(
            f"{len(gone)} image(s) left out as outliers: "
            + "; ".join(
                f"{r.name}: {r.reason}" + (f" ({r.rms_px:.3f} px)" if np.isfinite(r.rms_px) else "") for r in gone
            )
        )
    outl = [r for r in used if r.outlier]
    if outl:
        med = float(np.median([r.rms_px for r in used]))
        names = ", ".join(f"{r.name} ({r.rms_px:.3f} px)" for r in outl)
        out.append(
            f"{len(outl)} outlier image(s): {names}, against a median of {med:.3f} px: check them "
            f"(motion blur, bent board, wrong corners); --drop-outliers leaves them out"
        )
    bad = int(np.sum(~np.all(np.isfinite(border_rays), axis=1)))
    if bad:
        out.append(
            f"the fitted distortion folds back inside the image: {bad} of {len(border_rays)} border pixels tested "
            f"have no ray; the calibration is unusable near the image border (cover it with the board, or "
            f"use fewer coefficients)"
        )
    readable = [r for r in results if r.status in (rp.USED, rp.OUTLIER_DROPPED, rp.NOT_FOUND, rp.TOO_FEW)]
    missed = [r for r in readable if r.status in (rp.NOT_FOUND, rp.TOO_FEW)]
    if readable and len(missed) > len(readable) / 2:
        out.append(
            f"the board was not found in {len(missed)} of {len(readable)} readable images: check "
            f"--cols/--rows ({board.cols}x{board.rows} inner corners = {board.squares[0]}x{board.squares[1]} "
            f"squares) and --board"
        )
    return out
