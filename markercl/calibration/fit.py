"""Intrinsics from corner views: OpenCV's calibration, and its uncertainty.

The pinhole radial-tangential model is fitted by
``cv2.calibrateCameraExtended``, the fisheye (equidistant) model by
``cv2.fisheye.calibrate``. Both minimise the sum of squared reprojection
errors over the intrinsics and one board pose per view (Zhang's method,
then Levenberg-Marquardt).

Standard deviations of the intrinsics are computed the same way for both
models, from the Jacobian at the solution: with ``J = [J_i, J_p]`` split
into intrinsic and pose columns, the intrinsic block of ``(J^T J)^-1`` is the
inverse of the Schur complement
``S = J_i^T J_i - sum_v J_iv^T J_pv (J_pv^T J_pv)^-1 J_pv^T J_iv``
(the poses of different views are independent), and

    cov = sigma^2 S^-1,   sigma^2 = SSR / (2 N - P)

with ``SSR`` the sum of squared residuals, ``N`` the number of corners and
``P`` the number of estimated parameters (intrinsics plus six per view):
``sigma`` is the per-coordinate noise the residuals imply. The Jacobians
are OpenCV's own (``cv2.projectPoints``, ``cv2.fisheye.projectPoints``),
checked against finite differences in the tests. ``cv2.fisheye.calibrate``
returns no uncertainties; for the pinhole model the same computation
reproduces the ``stdDeviationsIntrinsics`` of
``cv2.calibrateCameraExtended`` (OpenCV 5.1 uses the same ``sigma^2``; the
tests compare the two to 1e-4), which is what makes it trustworthy for the
fisheye model.

These are the uncertainties *given the model and the detected corners*:
they shrink with more corners and say nothing about a wrong model or
biased corners.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from markercl.camera import Camera
from markercl.errors import MarkerclError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

__all__ = ["CameraFit", "FitError", "MODELS", "RADTAN_COEFFS", "fit_camera", "param_names", "projection_std_px"]

MODELS = ("radtan", "fisheye")
RADTAN_COEFFS = (4, 5, 8)
_RADTAN_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
_FISHEYE_NAMES = ("k1", "k2", "k3", "k4")
_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
# Schur complement conditioning beyond which the intrinsics are not determined
_MAX_COND = 1e14


class FitError(MarkerclError):
    """The views cannot determine a camera (too few, degenerate, OpenCV gave up)."""


def param_names(model: str, n_coeffs: int) -> tuple[str, ...]:
    """Names of the estimated intrinsics, in the order of :attr:`CameraFit.params`."""
    if model == "fisheye":
        return ("fx", "fy", "cx", "cy") + _FISHEYE_NAMES
    return ("fx", "fy", "cx", "cy") + _RADTAN_NAMES[:n_coeffs]


@dataclass(frozen=True)
class CameraFit:
    """A fitted camera and what the fit says about itself.

    Attributes:
        camera: the calibrated :class:`~markercl.camera.Camera`.
        rms_px: RMS reprojection error over all corners,
            ``sqrt(mean ||uv_observed - uv_projected||^2)``, pixels (OpenCV's definition).
        view_rms_px: ``(V,)`` the same per view.
        R_cb, t_cb: ``(V, 3, 3)``, ``(V, 3)`` board poses, ``X_c = R_cb X_b + t_cb``.
        residuals_px: per view ``(N_v, 2)`` observed minus projected pixels.
        param_names: names of the estimated intrinsics.
        params: ``(P,)`` their values.
        std: ``(P,)`` their standard deviations (``inf`` where not determined).
        sigma_px: per-coordinate residual standard deviation ``sqrt(SSR / (2N - P_all))``.
        cov: ``(P, P)`` covariance of the intrinsics.
        n_coeffs: number of distortion coefficients estimated.
    """

    camera: Camera
    rms_px: float
    view_rms_px: np.ndarray
    R_cb: np.ndarray
    t_cb: np.ndarray
    residuals_px: tuple[np.ndarray, ...]
    param_names: tuple[str, ...]
    params: np.ndarray
    std: np.ndarray
    sigma_px: float
    cov: np.ndarray
    n_coeffs: int

    @property
    def std_by_name(self) -> dict[str, float]:
        """The 1-sigma uncertainty of each intrinsic parameter, by name (pixels for ``fx fy cx cy``)."""
        return {n: float(s) for n, s in zip(self.param_names, self.std)}

    @property
    def determined(self) -> bool:
        """Whether every intrinsic has a finite standard deviation."""
        return bool(np.all(np.isfinite(self.std)))


def _check_views(object_points, uv_px) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if len(object_points) != len(uv_px):
        raise ValueError(f"{len(object_points)} object point sets but {len(uv_px)} pixel sets")
    objs, uvs = [], []
    for k, (o, u) in enumerate(zip(object_points, uv_px)):
        o = np.asarray(o, dtype=np.float64).reshape(-1, 3)
        u = np.asarray(u, dtype=np.float64).reshape(-1, 2)
        if o.shape[0] != u.shape[0]:
            raise ValueError(f"view {k}: {o.shape[0]} board points but {u.shape[0]} pixels")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(u))):
            raise ValueError(f"view {k}: non-finite points")
        if np.any(o[:, 2] != 0):
            raise ValueError(f"view {k}: board points must lie in the board plane z = 0")
        objs.append(o)
        uvs.append(u)
    return objs, uvs


def fit_camera(
    object_points: Sequence[ArrayLike],
    uv_px: Sequence[ArrayLike],
    image_size: tuple[int, int],
    model: str = "radtan",
    n_coeffs: int = 5,
    name: str = "",
) -> CameraFit:
    """Calibrate a camera from board views.

    Args:
        object_points: per view ``(N_v, 3)`` board points (``z = 0``), metres.
        uv_px: per view ``(N_v, 2)`` their detected pixels.
        image_size: ``(width, height)``.
        model: ``"radtan"`` (OpenCV pinhole) or ``"fisheye"``.
        n_coeffs: radtan only: 4 (``k1 k2 p1 p2``), 5 (``+ k3``) or 8
            (rational, ``+ k3 k4 k5 k6``). The fisheye model has 4.
        name: the camera's name.

    Raises:
        FitError: OpenCV cannot calibrate from these views.
        ValueError: inconsistent arrays (a programming error).
    """
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")
    if model == "radtan" and n_coeffs not in RADTAN_COEFFS:
        raise ValueError(f"radtan takes {RADTAN_COEFFS} distortion coefficients, not {n_coeffs}")
    if model == "fisheye":
        n_coeffs = 4
    objs, uvs = _check_views(object_points, uv_px)
    if len(objs) == 0:
        raise FitError("no views to calibrate from")
    w, h = (int(image_size[0]), int(image_size[1]))
    try:
        if model == "radtan":
            flags = {4: cv2.CALIB_FIX_K3, 5: 0, 8: cv2.CALIB_RATIONAL_MODEL}[n_coeffs]
            out = cv2.calibrateCameraExtended(
                [o.astype(np.float32) for o in objs],
                [u.astype(np.float32) for u in uvs],
                (w, h),
                None,
                None,
                flags=flags,
                criteria=_CRITERIA,
            )
            _, K, dist, rvecs, tvecs = out[:5]
            dist = np.asarray(dist, dtype=np.float64).reshape(-1)[:n_coeffs]
        else:
            flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
            _, K, dist, rvecs, tvecs = cv2.fisheye.calibrate(
                [o.reshape(-1, 1, 3) for o in objs],
                [u.reshape(-1, 1, 2) for u in uvs],
                (w, h),
                None,
                None,
                flags=flags,
                criteria=_CRITERIA,
            )
            dist = np.asarray(dist, dtype=np.float64).reshape(-1)
    except cv2.error as exc:
        detail = str(exc).strip().splitlines()
        raise FitError(
            f"OpenCV could not calibrate from these {len(objs)} views" + (f": {detail[-1].strip()}" if detail else "")
        ) from None
    K = np.asarray(K, dtype=np.float64)
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(dist))) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise FitError(f"the calibration diverged (K = {np.round(K, 3).tolist()}, dist = {np.round(dist, 4).tolist()})")
    K[0, 1] = 0.0
    camera = Camera(K=K, dist=dist, model=model, width=w, height=h, name=name)
    rvecs = [np.asarray(r, dtype=np.float64).reshape(3) for r in rvecs]
    tvecs = [np.asarray(t, dtype=np.float64).reshape(3) for t in tvecs]
    return _assess(camera, objs, uvs, rvecs, tvecs, n_coeffs)


def _project(camera: Camera, obj: np.ndarray, rvec: np.ndarray, tvec: np.ndarray):
    """OpenCV projection and Jacobian split into (intrinsic, pose) columns."""
    if camera.model == "radtan":
        uv, J = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.dist)
        J_pose, J_int = J[:, :6], J[:, 6:]
    else:
        uv, J = cv2.fisheye.projectPoints(
            obj.reshape(-1, 1, 3), rvec.reshape(3, 1), tvec.reshape(3, 1), camera.K, camera.dist
        )
        J_int, J_pose = J[:, :8], J[:, 8:14]
    return uv.reshape(-1, 2), J_int, J_pose


def _assess(camera: Camera, objs, uvs, rvecs, tvecs, n_coeffs: int) -> CameraFit:
    names = param_names(camera.model, n_coeffs)
    P = len(names)
    A = np.zeros((P, P))
    residuals = []
    ssr = 0.0
    n = 0
    for obj, uv, rv, tv in zip(objs, uvs, rvecs, tvecs):
        proj, J_int, J_pose = _project(camera, obj, rv, tv)
        r = uv - proj
        residuals.append(r)
        ssr += float(np.sum(r * r))
        n += obj.shape[0]
        C = J_pose.T @ J_pose
        B = J_int.T @ J_pose
        A += J_int.T @ J_int - B @ np.linalg.solve(C, B.T)
    dof = 2 * n - P - 6 * len(objs)
    sigma2 = ssr / dof if dof > 0 else np.inf
    A = 0.5 * (A + A.T)
    # scale to unit diagonal before inverting: the parameters span many orders of magnitude
    d = np.sqrt(np.maximum(np.diag(A), 0.0))
    std = np.full(P, np.inf)
    cov = np.full((P, P), np.inf)
    if np.all(d > 0) and np.isfinite(sigma2):
        As = A / np.outer(d, d)
        if np.linalg.cond(As) < _MAX_COND:
            cov = sigma2 * np.linalg.inv(As) / np.outer(d, d)
            std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if camera.model == "radtan":
        params = np.concatenate([[camera.fx, camera.fy, camera.cx, camera.cy], camera.dist[:n_coeffs]])
    else:
        params = np.concatenate([[camera.fx, camera.fy, camera.cx, camera.cy], camera.dist])
    view_rms = np.array([np.sqrt(np.mean(np.sum(r * r, axis=1))) for r in residuals])
    rms = float(np.sqrt(ssr / n))
    R_cb = np.stack([cv2.Rodrigues(rv)[0] for rv in rvecs])
    return CameraFit(
        camera=camera,
        rms_px=rms,
        view_rms_px=view_rms,
        R_cb=R_cb,
        t_cb=np.stack(tvecs),
        residuals_px=tuple(residuals),
        param_names=names,
        params=params,
        std=std,
        sigma_px=float(np.sqrt(sigma2)),
        cov=cov,
        n_coeffs=n_coeffs,
    )


def projection_std_px(fit: CameraFit, rays: ArrayLike) -> np.ndarray:
    """Standard deviation of where the fitted camera puts fixed rays, pixels.

    Propagates the intrinsics' covariance through the projection:
    ``sqrt(trace(J C J^T))`` per ray, the RMS over both axes of the 1-sigma
    position error, with ``J`` the ``2 x P`` Jacobian of the pixel with
    respect to the intrinsics. Evaluated on the rays of the image border it
    says how well the calibration is pinned down where the board did not
    reach. It is a linearised 1-sigma figure that trusts the corners to be
    unbiased: on simulated views the true error along the border was 0.4 to
    1.9 times it for the radtan model and up to 3.8 times it for the fisheye
    model (``docs/calibrate.md``); read it as the order of magnitude.

    Shapes: rays ``(N, 3)`` -> ``(N,)``; NaN for NaN rays.
    """
    rays = np.asarray(rays, dtype=np.float64).reshape(-1, 3)
    out = np.full(rays.shape[0], np.nan)
    ok = np.all(np.isfinite(rays), axis=1)
    if not np.any(ok) or not np.all(np.isfinite(fit.cov)):
        return out if np.all(np.isfinite(fit.cov)) else np.where(ok, np.inf, np.nan)
    cam = fit.camera
    zero = np.zeros(3)
    if cam.model == "radtan":
        _, J = cv2.projectPoints(rays[ok], zero, zero, cam.K, cam.dist[: fit.n_coeffs])
        J_int = J[:, 6:]
    else:
        _, J = cv2.fisheye.projectPoints(
            rays[ok].reshape(-1, 1, 3), zero.reshape(3, 1), zero.reshape(3, 1), cam.K, cam.dist
        )
        J_int = J[:, :8]
    J_int = J_int.reshape(-1, 2, J_int.shape[1])
    var = np.einsum("nip,pq,niq->n", J_int, fit.cov, J_int)
    out[ok] = np.sqrt(np.maximum(var, 0.0))
    return out
