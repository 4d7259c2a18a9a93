"""Calibrated camera: pixels to unit rays and back, with lens distortion.

Convention (``docs/conventions.md``): the camera frame is OpenCV's, x right,
y down, z forward along the optical axis, origin at the centre of
projection. Pixel coordinates are raw (distorted) image coordinates with the
origin at the *centre* of the top-left pixel, ``u`` to the right and ``v``
down, as in OpenCV.

Two distortion models:

``radtan``
    OpenCV's pinhole model (``plumb_bob`` in ROS, ``radtan`` in Kalibr,
    ``rational_polynomial`` with 8 coefficients), coefficients
    ``k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3, s4]]]``.
``fisheye``
    OpenCV's ``cv::fisheye`` model, the equidistant model of ROS and Kalibr,
    coefficients ``k1, k2, k3, k4`` on the angle from the optical axis.

Undistortion (pixels to rays) is solved to machine precision: an initial
value from ``cv2.undistortPoints`` with explicit termination criteria (its
default of five fixed iterations is off by pixels at strong distortion),
then Newton steps on the analytic Jacobian of the forward model. Pixels that
no ray projects to (outside the part of the image where the radial
distortion is monotonic) come back as NaN rays, never as a wrong ray.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from markercl import _compiled as _switch
from markercl.geometry import as_points

__all__ = ["Camera", "MODELS"]

MODELS = ("radtan", "fisheye")
_FISHEYE_STEPS = 60  # Newton steps (bisection where a step leaves the bracket) of the fisheye inverse

# Termination criteria for cv2.undistortPoints: iterate to convergence (the
# default is five fixed iterations with no convergence test).
# (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, max iterations, epsilon); cv2 is imported
# lazily so that importing the camera model (e.g. from the solvers) does not load OpenCV.
_CV_CRITERIA = (1 + 2, 200, 1e-12)
_NEWTON_STEPS = 8
_NEWTON_STEPS_FALLBACK = 30  # from the radial inverse, where OpenCV's first guess failed
# A pixel whose re-projection misses it by more than this is declared
# outside the invertible part of the image.
_ROUNDTRIP_TOL_PX = 1e-6


def _cv_undistort(uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """``cv2.undistortPoints`` iterated to convergence, in OpenCV 5.x and 4.x.

    OpenCV 5 takes ``criteria`` in ``undistortPoints`` (and dropped
    ``undistortPointsIter``); OpenCV 4 needs ``undistortPointsIter`` for it.
    """
    undistort_iter = _cv_undistort_iter()
    if undistort_iter is not None:
        return undistort_iter(uv, K, dist, None, None, _CV_CRITERIA)
    import cv2

    return cv2.undistortPoints(uv, K, dist, criteria=_CV_CRITERIA)


@functools.cache
def _cv_undistort_iter():
    """OpenCV 4's ``cv2.undistortPointsIter``, or None (OpenCV 5): looked up once, since ``hasattr`` on
    the ``cv2`` module costs about 2 microseconds (a tenth of the undistortion of two LEDs)."""
    import cv2

    return getattr(cv2, "undistortPointsIter", None)


def _smoke_rays(k) -> None:
    """Compile :func:`markercl._camera_numba.rays_radtan` for the arguments ``rays_from_few_pixels`` passes."""
    z = np.zeros((1, 2))
    cam = np.ones(k.CAM)
    cam.flags.writeable = False  # as Camera._kernel_params: numba compiles read-only arrays apart
    k.rays_radtan(z, z, z, cam, 1, 1e-6)


@functools.cache
def _load_rays_kernel():
    """:mod:`markercl._camera_numba`, compiled, or None (:func:`markercl._compiled.load_kernel`)."""
    return _switch.load_kernel("markercl._camera_numba", _smoke_rays, "the compiled camera model", "the Python code")


def _rays_kernel():
    """The compiled rays (:func:`markercl._camera_numba.rays_radtan`) if they are to be used
    (:func:`markercl._compiled.set_compiled`), else None."""
    if _switch.switched_off():
        return None
    return _load_rays_kernel()


def _radtan_coeffs(dist: np.ndarray) -> np.ndarray:
    """Pad OpenCV radtan coefficients to 12 (k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4)."""
    d = np.zeros(12)
    d[: min(len(dist), 12)] = dist[:12]
    return d


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated camera.

    Attributes:
        K: ``(3, 3)`` intrinsic matrix (``fx, fy, cx, cy`` and an optional skew).
        dist: distortion coefficients, 1-D, in the order of the model's
            OpenCV function (see the module docstring).
        model: ``"radtan"`` or ``"fisheye"``.
        width, height: image size in pixels (``None`` where the calibration
            file does not say).
        name: a label, for messages and logs.
        source: the file it was loaded from, if any.

    Raises:
        ValueError: an unknown model, non-finite parameters, a ``K`` that is
            not an intrinsic matrix, a number of coefficients the model does
            not take, a tilted sensor (14 radtan coefficients with
            ``tau_x, tau_y != 0``), or a size that is not a positive integer.

    Convention:
        OpenCV camera frame and raw pixels (``docs/conventions.md``, "Pixels and rays").
    """

    K: np.ndarray
    dist: np.ndarray
    model: str = "radtan"
    width: int | None = None
    height: int | None = None
    name: str = ""
    source: str | None = None
    _max_radius: float = field(default=np.inf, init=False, repr=False)
    _coeffs: tuple = field(default=(), init=False, repr=False)  # radtan: 12 Python floats
    _intrinsics: tuple = field(default=(), init=False, repr=False)  # fx, skew, cx, fy, cy as Python floats
    # the same and the coefficients as one array, for the compiled kernels (markercl._camera_numba.CAM)
    _kernel_params: np.ndarray | None = field(default=None, init=False, repr=False)
    _kernel_model: int = field(default=0, init=False, repr=False)  # MODELS.index: _camera_numba.RADTAN, FISHEYE

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64).reshape(3, 3)
        dist = np.array(self.dist, dtype=np.float64).reshape(-1)
        if self.model not in MODELS:
            raise ValueError(f"unknown camera model {self.model!r}; expected one of {MODELS}")
        if not np.all(np.isfinite(K)) or not np.all(np.isfinite(dist)):
            raise ValueError("camera parameters must be finite")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
            raise ValueError(f"not an intrinsic matrix (need fx, fy > 0 and last row 0 0 1): {K.tolist()}")
        if self.model == "fisheye":
            if dist.size not in (0, 4):
                raise ValueError(f"the fisheye model takes 4 distortion coefficients, got {dist.size}")
            dist = np.pad(dist, (0, 4 - dist.size))
        else:
            if dist.size not in (0, 4, 5, 8, 12, 14):
                raise ValueError(f"radtan takes 4, 5, 8, 12 or 14 distortion coefficients, got {dist.size}")
            if dist.size == 14 and np.any(dist[12:] != 0):
                raise ValueError("the tilted-sensor model (tau_x, tau_y != 0) is not supported")
        for attr in ("width", "height"):
            v = getattr(self, attr)
            if v is not None and (int(v) != v or v <= 0):
                raise ValueError(f"{attr} must be a positive integer, got {v!r}")
        K.setflags(write=False)
        dist.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        if self.width is not None:
            object.__setattr__(self, "width", int(self.width))
        if self.height is not None:
            object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "_coeffs", tuple(float(c) for c in _radtan_coeffs(dist)))
        object.__setattr__(
            self, "_intrinsics", tuple(float(K[i, j]) for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2)))
        )
        object.__setattr__(self, "_max_radius", self._compute_max_radius())
        kp = np.array((*self._intrinsics, self._max_radius, *self._coeffs), dtype=np.float64)
        kp.setflags(write=False)
        object.__setattr__(self, "_kernel_params", kp)
        object.__setattr__(self, "_kernel_model", MODELS.index(self.model))

    # ------------------------------------------------------------------ basics
    @property
    def fx(self) -> float:
        """Focal length along ``u`` (pixels)."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along ``v`` (pixels)."""
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        """Principal point ``u`` (pixels, OpenCV origin at the centre of the top-left pixel)."""
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        """Principal point ``v`` (pixels)."""
        return float(self.K[1, 2])

    @property
    def size(self) -> tuple[int, int] | None:
        """``(width, height)`` or ``None``."""
        if self.width is None or self.height is None:
            return None
        return (self.width, self.height)

    @property
    def max_radius(self) -> float:
        """Largest undistorted normalised radius (tan of the angle off axis for
        radtan, the angle itself for fisheye) up to which the distortion is
        invertible; ``inf`` where it always is."""
        return self._max_radius

    def with_name(self, name: str) -> Camera:
        """The same camera under another label."""
        return replace(self, name=name)

    def __repr__(self) -> str:
        size = f"{self.width}x{self.height}" if self.size else "size unknown"
        return (
            f"Camera({self.name or 'unnamed'}: {self.model}, fx={self.fx:.2f} fy={self.fy:.2f} "
            f"cx={self.cx:.2f} cy={self.cy:.2f}, dist={np.round(self.dist, 6).tolist()}, {size})"
        )

    def diagonal_fov(self) -> float:
        """Diagonal field of view: the angle between the rays of two opposite image corners.

        Returns:
            The angle in radians (NaN if a corner is outside the invertible part of the image).

        Raises:
            ValueError: the camera's image size is not known.
        """
        if self.size is None:
            raise ValueError("diagonal_fov needs the image size")
        w, h = self.size
        rays = self.rays_from_pixels(np.array([[-0.5, -0.5], [w - 0.5, h - 0.5]]))
        return float(np.arccos(np.clip(np.dot(rays[0], rays[1]), -1, 1)))

    # ----------------------------------------------------------- forward model
    def _pixels_from_distorted(self, xy_d: np.ndarray) -> np.ndarray:
        K = self.K
        u = K[0, 0] * xy_d[..., 0] + K[0, 1] * xy_d[..., 1] + K[0, 2]
        v = K[1, 1] * xy_d[..., 1] + K[1, 2]
        return np.stack([u, v], axis=-1)

    def _distorted_from_pixels(self, uv: np.ndarray) -> np.ndarray:
        K = self.K
        y = (uv[..., 1] - K[1, 2]) / K[1, 1]
        x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        return np.stack([x, y], axis=-1)

    def distort_normalized(self, xy: ArrayLike, jacobian: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Radtan distortion: normalised pinhole coordinates ``(x/z, y/z)`` to distorted ones.

        OpenCV's ``projectPoints`` model (radial, optionally rational,
        tangential and thin-prism terms) before the intrinsic matrix.

        Args:
            xy: (..., 2) undistorted normalised coordinates.
            jacobian: also return the derivative.

        Returns:
            (..., 2) distorted normalised coordinates; with ``jacobian`` also
            their (..., 2, 2) derivative ``d xy_d / d xy``.

        Raises:
            ValueError: the model is not ``radtan`` (the fisheye model is
                defined on rays, see :meth:`pixels_from_rays`), or the last
                axis of ``xy`` is not 2 long.
        """
        if self.model != "radtan":
            raise ValueError("distort_normalized is defined for the radtan model only")
        xy = as_points(xy, "xy", dim=2)
        # Python floats and no work for absent terms: this runs on a few points per call in the
        # per-frame refinement, where numpy's per-operation overhead is the cost
        k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = self._coeffs
        rational = k4 != 0.0 or k5 != 0.0 or k6 != 0.0
        prism = s1 != 0.0 or s2 != 0.0 or s3 != 0.0 or s4 != 0.0
        # the same expressions (and so the same rounding) as the full model; absent terms are exact zeros
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        num = 1 + k1 * r2 + k2 * r4 + k3 * r6
        if rational:
            den = 1 + k4 * r2 + k5 * r4 + k6 * r6
            rad = num / den
        else:
            rad = num
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        if prism:
            xd = xd + s1 * r2 + s2 * r4
            yd = yd + s3 * r2 + s4 * r4
        out = np.stack([xd, yd], axis=-1)
        if not jacobian:
            return out
        dnum = k1 + 2 * k2 * r2 + 3 * k3 * r4  # d num / d r2
        if rational:
            dden = k4 + 2 * k5 * r2 + 3 * k6 * r4
            drad = (dnum * den - num * dden) / (den * den)  # d rad / d r2
        else:
            drad = dnum
        # d r2/dx = 2x, d r2/dy = 2y
        J = np.empty(xy.shape[:-1] + (2, 2))
        J[..., 0, 0] = rad + x * drad * 2 * x + 2 * p1 * y + p2 * 6 * x
        J[..., 0, 1] = x * drad * 2 * y + 2 * p1 * x + p2 * 2 * y
        J[..., 1, 0] = y * drad * 2 * x + p1 * 2 * x + 2 * p2 * y
        J[..., 1, 1] = rad + y * drad * 2 * y + p1 * 6 * y + 2 * p2 * x
        if prism:
            J[..., 0, 0] += (s1 + 2 * s2 * r2) * 2 * x
            J[..., 0, 1] += (s1 + 2 * s2 * r2) * 2 * y
            J[..., 1, 0] += (s3 + 2 * s4 * r2) * 2 * x
            J[..., 1, 1] += (s3 + 2 * s4 * r2) * 2 * y
        return out, J

    def _fisheye_theta_d(self, theta, derivative: bool = False):
        k1, k2, k3, k4 = self.dist
        t2 = theta * theta
        poly = 1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
        td = theta * poly
        if not derivative:
            return td
        dtd = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        return td, dtd

    def pixels_from_rays(self, rays: ArrayLike, jacobian: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Project directions or points in the camera frame to raw pixels.

        Args:
            rays: (..., 3) directions or points in the camera frame (need not be unit).
            jacobian: also return ``d uv / d ray``.

        Returns:
            (..., 2) pixel coordinates, NaN where the point does not project
            into the model's valid domain (behind a pinhole camera, beyond the
            radius where the distortion folds back); with ``jacobian`` also
            the (..., 2, 3) derivative (NaN where the pixel is).

        Raises:
            ValueError: the last axis of ``rays`` is not 3 long.

        Convention:
            Camera frame x right, y down, z forward; raw pixels with the
            origin at the centre of the top-left pixel (``docs/conventions.md``,
            "Pixels and rays").
        """
        X = as_points(rays, "rays")
        x, y, z = X[..., 0], X[..., 1], X[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.model == "radtan":
                zs = np.where(z > 0, z, np.nan)
                xy = np.stack([x / zs, y / zs], axis=-1)
                r = np.hypot(xy[..., 0], xy[..., 1])
                valid = (z > 0) & (r <= self._max_radius)
                if jacobian:
                    xy_d, Jd = self.distort_normalized(xy, jacobian=True)
                else:
                    xy_d = self.distort_normalized(xy)
            else:
                rho = np.hypot(x, y)
                theta = np.arctan2(rho, z)
                valid = (theta <= self._max_radius) & (np.abs(X).sum(axis=-1) > 0)
                if jacobian:
                    td, dtd = self._fisheye_theta_d(theta, derivative=True)
                else:
                    td = self._fisheye_theta_d(theta)
                small = rho < 1e-12 * np.maximum(np.abs(z), 1e-300)
                rs = np.where(small, 1.0, rho)
                g = np.where(small, 1.0 / np.where(z > 0, z, np.nan), td / rs)
                xy_d = np.stack([g * x, g * y], axis=-1)
            uv = self._pixels_from_distorted(xy_d)
            uv = np.where(valid[..., None], uv, np.nan)
            if not jacobian:
                return uv
            A = self.K[:2, :2]
            if self.model == "radtan":
                # d xy / d X
                Jp = np.zeros(X.shape[:-1] + (2, 3))
                Jp[..., 0, 0] = 1 / zs
                Jp[..., 1, 1] = 1 / zs
                Jp[..., 0, 2] = -x / (zs * zs)
                Jp[..., 1, 2] = -y / (zs * zs)
                J = A @ Jd @ Jp
            else:
                n2 = rho * rho + z * z
                dth = np.stack([z * x / (rs * n2), z * y / (rs * n2), -rho / n2], axis=-1)
                # g = td / rho ; dg = (dtd * dth * rho - td * drho) / rho^2
                drho = np.stack([x / rs, y / rs, np.zeros_like(x)], axis=-1)
                dg = (dtd[..., None] * dth * rs[..., None] - td[..., None] * drho) / (rs * rs)[..., None]
                Jxy = np.empty(X.shape[:-1] + (2, 3))
                Jxy[..., 0, :] = x[..., None] * dg
                Jxy[..., 1, :] = y[..., None] * dg
                Jxy[..., 0, 0] += g
                Jxy[..., 1, 1] += g
                # on the axis the model is a pinhole to first order
                zz = np.where(z > 0, z, np.nan)
                Jax = np.zeros(X.shape[:-1] + (2, 3))
                Jax[..., 0, 0] = 1 / zz
                Jax[..., 1, 1] = 1 / zz
                Jxy = np.where(small[..., None, None], Jax, Jxy)
                J = A @ Jxy
            J = np.where(valid[..., None, None], J, np.nan)
            return uv, J

    def _project_one(self, x: float, y: float, z: float, jacobian: bool = True) -> tuple[float, ...] | None:
        """:meth:`pixels_from_rays` (with the Jacobian) of one point, on Python floats.

        The same model, term for term, for the solvers' one-pose path (``markercl.solver.solve_one``),
        where numpy's per-call overhead on a handful of points is the whole cost.

        Returns:
            ``(u, v, du/dx, du/dy, du/dz, dv/dx, dv/dy, dv/dz)`` (``(u, v)`` without ``jacobian``),
            or None where the point does not project into the model's valid domain (where
            :meth:`pixels_from_rays` gives NaN).
        """
        fx, sk, cx, fy, cy = self._intrinsics
        if self.model == "radtan":
            if not z > 0.0:
                return None
            xn = x / z
            yn = y / z
            if not math.hypot(xn, yn) <= self._max_radius:
                return None
            k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = self._coeffs
            r2 = xn * xn + yn * yn
            r4 = r2 * r2
            num = 1 + k1 * r2 + k2 * r4 + k3 * (r4 * r2)
            rational = k4 != 0.0 or k5 != 0.0 or k6 != 0.0
            if rational:
                den = 1 + k4 * r2 + k5 * r4 + k6 * (r4 * r2)
                rad = num / den
            else:
                rad = num
            xd = xn * rad + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
            yd = yn * rad + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
            prism = s1 != 0.0 or s2 != 0.0 or s3 != 0.0 or s4 != 0.0
            if prism:
                xd = xd + s1 * r2 + s2 * r4
                yd = yd + s3 * r2 + s4 * r4
            if not jacobian:
                return (fx * xd + sk * yd + cx, fy * yd + cy)
            dnum = k1 + 2 * k2 * r2 + 3 * k3 * r4
            if rational:
                drad = (dnum * den - num * (k4 + 2 * k5 * r2 + 3 * k6 * r4)) / (den * den)
            else:
                drad = dnum
            a = rad + xn * drad * 2 * xn + 2 * p1 * yn + p2 * 6 * xn
            b = xn * drad * 2 * yn + 2 * p1 * xn + p2 * 2 * yn
            c = yn * drad * 2 * xn + p1 * 2 * xn + 2 * p2 * yn
            d = rad + yn * drad * 2 * yn + p1 * 6 * yn + 2 * p2 * xn
            if prism:
                e = s1 + 2 * s2 * r2
                f = s3 + 2 * s4 * r2
                a += e * 2 * xn
                b += e * 2 * yn
                c += f * 2 * xn
                d += f * 2 * yn
            # K[:2, :2] @ d(xd, yd)/d(xn, yn) @ d(xn, yn)/dX, d(xn, yn)/dX = [[1/z, 0, -x/z^2], [0, 1/z, -y/z^2]]
            m00, m01 = fx * a + sk * c, fx * b + sk * d
            m10, m11 = fy * c, fy * d
            iz = 1 / z
            ex = -x / (z * z)
            ey = -y / (z * z)
            return (
                fx * xd + sk * yd + cx,
                fy * yd + cy,
                m00 * iz,
                m01 * iz,
                m00 * ex + m01 * ey,
                m10 * iz,
                m11 * iz,
                m10 * ex + m11 * ey,
            )
        rho = math.hypot(x, y)
        theta = math.atan2(rho, z)
        if not (theta <= self._max_radius and abs(x) + abs(y) + abs(z) > 0):
            return None
        k1, k2, k3, k4 = self._coeffs[:4]
        t2 = theta * theta
        td = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
        if not jacobian:
            if rho < 1e-12 * max(abs(z), 1e-300):
                if not z > 0.0:
                    return None
                g = 1.0 / z
            else:
                g = td / rho
            return (fx * (g * x) + sk * (g * y) + cx, fy * (g * y) + cy)
        dtd = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        if rho < 1e-12 * max(abs(z), 1e-300):  # on the axis: a pinhole to first order
            if not z > 0.0:
                return None
            g = 1.0 / z
            j00, j01, j02, j10, j11, j12 = g, 0.0, 0.0, 0.0, g, 0.0
        else:
            g = td / rho
            n2 = rho * rho + z * z
            rn = rho * n2
            r2 = rho * rho
            # g = td / rho: dg = (dtd * dtheta * rho - td * drho) / rho^2, dtheta = (z x, z y, -rho^2) / (rho n2)
            dgx = (dtd * (z * x / rn) * rho - td * (x / rho)) / r2
            dgy = (dtd * (z * y / rn) * rho - td * (y / rho)) / r2
            dgz = (dtd * (-rho / n2) * rho - td * 0.0) / r2
            j00, j01, j02 = x * dgx + g, x * dgy, x * dgz
            j10, j11, j12 = y * dgx, y * dgy + g, y * dgz
        xd, yd = g * x, g * y
        return (
            fx * xd + sk * yd + cx,
            fy * yd + cy,
            fx * j00 + sk * j10,
            fx * j01 + sk * j11,
            fx * j02 + sk * j12,
            fy * j10,
            fy * j11,
            fy * j12,
        )

    # ----------------------------------------------------------- inverse model
    def rays_from_pixels(self, uv_px: ArrayLike) -> np.ndarray:
        """Unit rays in the camera frame from raw pixels (exact undistortion).

        Accurate to machine precision: the round trip pixel -> ray -> pixel
        stays well below 1e-6 px, and every ray is checked by re-projecting it.

        Args:
            uv_px: (..., 2) raw (distorted) pixel coordinates.

        Returns:
            (..., 3) unit rays; NaN rays for non-finite pixels and for pixels
            outside the part of the image the model can invert.

        Raises:
            ValueError: the last axis of ``uv_px`` is not 2 long.

        Convention:
            ``docs/conventions.md``, "Pixels and rays".
        """
        uv = as_points(uv_px, "uv_px", dim=2)
        shape = uv.shape[:-1]
        flat = uv.reshape(-1, 2)
        out = np.full((flat.shape[0], 3), np.nan)
        finite = np.all(np.isfinite(flat), axis=1)
        if np.any(finite):
            out[finite] = self._rays_finite(flat[finite])
        return out.reshape(shape + (3,))

    def rays_from_few_pixels(self, uv_px: ArrayLike) -> np.ndarray:
        """:meth:`rays_from_pixels` for a handful of pixels (the LEDs of one frame), several times faster.

        The same model and the same checks on Python floats: OpenCV's first guess, Newton's method
        on the distortion, the re-projection test. Rays agree with :meth:`rays_from_pixels` to a few
        units in the last place (the 2 x 2 Newton solves are rounded differently); where a pixel
        needs more (OpenCV's guess diverges, a fisheye pixel far off axis), the whole call is
        :meth:`rays_from_pixels`'s. For more than a few points :meth:`rays_from_pixels` is faster.

        Args:
            uv_px: (..., 2) raw (distorted) pixel coordinates.

        Returns:
            (..., 3) unit rays; NaN rays for non-finite pixels and for pixels outside the part of
            the image the model can invert.

        Raises:
            ValueError: the last axis of ``uv_px`` is not 2 long.
        """
        uv = as_points(uv_px, "uv_px", dim=2)
        flat = uv.reshape(-1, 2)
        pts = flat.tolist()
        if not all(math.isfinite(u) and math.isfinite(v) for u, v in pts):
            return self.rays_from_pixels(uv)
        fx, sk, cx, fy, cy = self._intrinsics
        xy_d = [((u - cx - sk * ((v - cy) / fy)) / fx, (v - cy) / fy) for u, v in pts]
        if self.model == "radtan" and (k := _rays_kernel()) is not None:  # compiled: the same rays
            distorted = self._coeffs != (0.0,) * 12
            first = _cv_undistort(flat.reshape(-1, 1, 2), self.K, self.dist).reshape(-1, 2) if distorted else None
            xy0 = np.array(xy_d)
            rays = k.rays_radtan(
                xy0 if first is None else first,
                xy0,
                np.array(pts),  # (a fresh array: the caller's may be read-only or strided, another compilation)
                self._kernel_params,
                _NEWTON_STEPS if distorted else 0,
                _ROUNDTRIP_TOL_PX,
            )
            if rays.shape[0] != flat.shape[0]:
                return self.rays_from_pixels(uv)
            return rays.reshape(uv.shape[:-1] + (3,))
        if self.model == "radtan":
            if self._coeffs == (0.0,) * 12:
                xy = xy_d
            else:
                first = _cv_undistort(flat.reshape(-1, 1, 2), self.K, self.dist).reshape(-1, 2).tolist()
                xy = [p0 if math.isfinite(p0[0]) and math.isfinite(p0[1]) else d for p0, d in zip(first, xy_d)]
                xy = self._undistort_newton_one(xy, xy_d)
                if xy is None:
                    return self.rays_from_pixels(uv)
            rays = []
            for (x, y), (u, v) in zip(xy, pts):
                n = math.sqrt(x * x + y * y + 1.0)
                ray = (x / n, y / n, 1.0 / n)
                back = self._project_one(*ray, jacobian=False)
                if not math.hypot(x, y) <= self._max_radius or back is None:
                    return self.rays_from_pixels(uv)
                du, dv = back[0] - u, back[1] - v
                if not math.sqrt(du * du + dv * dv) < _ROUNDTRIP_TOL_PX:
                    return self.rays_from_pixels(uv)
                rays.append(ray)
        else:
            rays = []
            for (xd, yd), (u, v) in zip(xy_d, pts):
                rd = math.hypot(xd, yd)
                theta = self._fisheye_theta_one(rd)
                if not (math.isfinite(theta) and theta <= self._max_radius):
                    return self.rays_from_pixels(uv)
                scale = math.sin(theta) / rd if rd > 0 else 1.0
                x, y, z = xd * scale, yd * scale, math.cos(theta)
                n = math.sqrt(x * x + y * y + z * z)
                ray = (x / n, y / n, z / n)
                back = self._project_one(*ray, jacobian=False)
                if back is None:
                    return self.rays_from_pixels(uv)
                du, dv = back[0] - u, back[1] - v
                if not math.sqrt(du * du + dv * dv) < _ROUNDTRIP_TOL_PX:
                    return self.rays_from_pixels(uv)
                rays.append(ray)
        return np.array(rays).reshape(uv.shape[:-1] + (3,))

    def _undistort_newton_one(self, xy: list, xy_d: list) -> list | None:
        """:meth:`_undistort_newton` on Python floats (None if a step is not finite)."""
        k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = self._coeffs
        rational = k4 != 0.0 or k5 != 0.0 or k6 != 0.0
        prism = s1 != 0.0 or s2 != 0.0 or s3 != 0.0 or s4 != 0.0
        xy = [list(p0) for p0 in xy]
        for _ in range(_NEWTON_STEPS):
            small = True
            for p0, (xt, yt) in zip(xy, xy_d):
                x, y = p0
                r2 = x * x + y * y
                r4 = r2 * r2
                num = 1 + k1 * r2 + k2 * r4 + k3 * (r4 * r2)
                dnum = k1 + 2 * k2 * r2 + 3 * k3 * r4
                if rational:
                    den = 1 + k4 * r2 + k5 * r4 + k6 * (r4 * r2)
                    rad = num / den
                    drad = (dnum * den - num * (k4 + 2 * k5 * r2 + 3 * k6 * r4)) / (den * den)
                else:
                    rad, drad = num, dnum
                fx_ = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
                fy_ = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
                a = rad + x * drad * 2 * x + 2 * p1 * y + p2 * 6 * x
                b = x * drad * 2 * y + 2 * p1 * x + p2 * 2 * y
                c = y * drad * 2 * x + p1 * 2 * x + 2 * p2 * y
                d = rad + y * drad * 2 * y + p1 * 6 * y + 2 * p2 * x
                if prism:
                    fx_ = fx_ + s1 * r2 + s2 * r4
                    fy_ = fy_ + s3 * r2 + s4 * r4
                    e = s1 + 2 * s2 * r2
                    f = s3 + 2 * s4 * r2
                    a, b, c, d = a + e * 2 * x, b + e * 2 * y, c + f * 2 * x, d + f * 2 * y
                ex, ey = fx_ - xt, fy_ - yt
                det = a * d - b * c
                if not (math.isfinite(det) and det != 0.0):
                    return None
                sx = (d * ex - b * ey) / det
                sy = (a * ey - c * ex) / det
                if not (math.isfinite(sx) and math.isfinite(sy)):
                    return None
                p0[0], p0[1] = x - sx, y - sy
                small = small and abs(sx) < 1e-15 * (1 + abs(p0[0])) and abs(sy) < 1e-15 * (1 + abs(p0[1]))
            if small:
                break
        return xy

    def _fisheye_theta_one(self, rd: float) -> float:
        """:meth:`_fisheye_solve_theta` for one radius on Python floats."""
        k1, k2, k3, k4 = self._coeffs[:4]
        theta = min(rd, self._max_radius if math.isfinite(self._max_radius) else math.pi)
        lo, hi = 0.0, min(self._max_radius, math.pi)
        for _ in range(_FISHEYE_STEPS):
            t2 = theta * theta
            td = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
            dtd = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
            if td < rd:
                lo = max(lo, theta)
            else:
                hi = min(hi, theta)
            raw = theta - (td - rd) / (dtd if dtd > 1e-12 else 1e-12)
            theta_new = min(max(raw, 0.0), math.pi) if lo <= raw <= hi else 0.5 * (lo + hi)
            done = abs(theta_new - theta) < 1e-16 * (1 + theta)
            theta = theta_new
            if done:
                break
        return theta

    def _rays_finite(self, uv: np.ndarray) -> np.ndarray:
        xy_d = self._distorted_from_pixels(uv)
        if self.model == "radtan":
            if np.any(self.dist != 0):
                init = _cv_undistort(uv.reshape(-1, 1, 2), self.K, self.dist)
                xy = init.reshape(-1, 2).astype(np.float64)
                bad = ~np.all(np.isfinite(xy), axis=1)
                xy[bad] = xy_d[bad]
                xy = self._undistort_newton(xy, xy_d, _NEWTON_STEPS)
            else:
                xy = xy_d
            rays, ok = self._radtan_rays(xy, uv)
            if not np.all(ok) and np.any(self.dist != 0):
                # OpenCV's fixed-point iteration diverges where the distortion is strong (a wide
                # pincushion lens far off axis): start again from the exact inverse of the radial part
                redo = np.flatnonzero(~ok)
                xy = self._undistort_newton(self._radial_inverse(xy_d[redo]), xy_d[redo], _NEWTON_STEPS_FALLBACK)
                rays[redo], ok[redo] = self._radtan_rays(xy, uv[redo])
            rays[~ok] = np.nan
            return rays
        rd = np.hypot(xy_d[:, 0], xy_d[:, 1])
        theta = self._fisheye_solve_theta(rd)
        ok = np.isfinite(theta) & (theta <= self._max_radius)
        theta = np.where(ok, theta, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(rd > 0, np.sin(theta) / np.where(rd > 0, rd, 1.0), 1.0)
        rays = np.stack([xy_d[:, 0] * scale, xy_d[:, 1] * scale, np.cos(theta)], axis=1)
        # on the axis, sin(theta)/rd -> 1 (theta_d ~ theta); keep unit norm
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        # verify: re-project and compare with the input pixel
        back = self.pixels_from_rays(rays)
        err = np.linalg.norm(back - uv, axis=1)
        ok = ok & (err < _ROUNDTRIP_TOL_PX)
        rays[~ok] = np.nan
        return rays

    def _radtan_rays(self, xy: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit rays of undistorted points ``xy`` (M, 2) and whether each is right: inside the invertible
        radius and re-projecting onto its pixel ``uv`` (M, 2)."""
        rays = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        r = np.hypot(xy[:, 0], xy[:, 1])
        back = self.pixels_from_rays(rays)
        err = np.linalg.norm(back - uv, axis=1)
        return rays, (r <= self._max_radius) & (err < _ROUNDTRIP_TOL_PX)

    def _undistort_newton(self, xy: np.ndarray, xy_d: np.ndarray, steps: int) -> np.ndarray:
        """Newton's method on ``distort_normalized(xy) = xy_d`` from ``xy`` (M, 2), at most ``steps`` steps."""
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for _ in range(steps):
                f, J = self.distort_normalized(xy, jacobian=True)
                res = f - xy_d
                try:
                    step = np.linalg.solve(J, res[..., None])[..., 0]
                except np.linalg.LinAlgError:  # a point exactly where the distortion folds: no step there
                    step = np.zeros_like(xy)
                    good = np.linalg.det(J) != 0
                    step[good] = np.linalg.solve(J[good], res[good][..., None])[..., 0]
                step = np.where(np.isfinite(step), step, 0.0)
                xy = xy - step
                if np.all(np.abs(step) < 1e-15 * (1 + np.abs(xy))):
                    break
        return xy

    def _radial_inverse(self, xy_d: np.ndarray) -> np.ndarray:
        """Undistorted points (M, 2) with the radial part of the model inverted exactly (bisection on the
        radius, where the radial map increases) and the tangential and thin-prism terms ignored."""
        k1, k2, _, _, k3, k4, k5, k6 = self._coeffs[:8]
        rd = np.hypot(xy_d[:, 0], xy_d[:, 1])
        lo = np.zeros_like(rd)
        hi = np.full_like(rd, min(self._max_radius, 20.0))
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            m2 = mid * mid
            f = mid * (1 + m2 * (k1 + m2 * (k2 + m2 * k3))) / (1 + m2 * (k4 + m2 * (k5 + m2 * k6)))
            below = f < rd
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        r = 0.5 * (lo + hi)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(rd > 0, r / np.where(rd > 0, rd, 1.0), 1.0)
        return xy_d * scale[:, None]

    def _fisheye_solve_theta(self, rd: np.ndarray) -> np.ndarray:
        """Solve theta_d(theta) = rd for theta in [0, max_radius]: Newton's method, bisection of the
        bracket where a step would leave it (near ``max_radius`` the derivative vanishes and a plain
        Newton step from ``theta = rd`` overshoots to 0 and back, for ever)."""
        theta = np.minimum(rd, self._max_radius if np.isfinite(self._max_radius) else np.pi)
        lo = np.zeros_like(theta)
        hi = np.full_like(theta, min(self._max_radius, np.pi))
        for _ in range(_FISHEYE_STEPS):
            td, dtd = self._fisheye_theta_d(theta, derivative=True)
            below = td < rd
            lo = np.where(below, np.maximum(lo, theta), lo)
            hi = np.where(below, hi, np.minimum(hi, theta))
            raw = theta - (td - rd) / np.where(dtd > 1e-12, dtd, 1e-12)
            inside = (raw >= lo) & (raw <= hi)
            theta_new = np.where(inside, np.clip(raw, 0.0, np.pi), 0.5 * (lo + hi))
            if np.all(np.abs(theta_new - theta) < 1e-16 * (1 + theta)):
                theta = theta_new
                break
            theta = theta_new
        return theta

    def _compute_max_radius(self) -> float:
        """Where the radial map stops increasing (first zero of its derivative)."""
        if self.model == "radtan":
            k1, k2, p1, p2, k3, k4, k5, k6 = _radtan_coeffs(self.dist)[:8]
            if not np.any([k1, k2, k3, k4, k5, k6]):
                return np.inf
            r = np.linspace(0.0, 20.0, 200001)[1:]
            r2 = r * r
            num = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
            den = 1 + k4 * r2 + k5 * r2**2 + k6 * r2**3
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # a pole of the rational model
                f = r * num / den
                bad = (np.diff(f) <= 0) | (den[1:] <= 0)
            if not np.any(bad):
                return np.inf
            return float(r[np.argmax(bad)])
        theta = np.linspace(0.0, np.pi, 100001)[1:]
        td = self._fisheye_theta_d(theta)
        bad = np.diff(td) <= 0
        if not np.any(bad):
            return float(np.pi)
        return float(theta[np.argmax(bad)])
