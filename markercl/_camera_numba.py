"""The camera models of :mod:`markercl.camera` for numba (the optional ``fast`` extra).

:func:`project` is :meth:`markercl.camera.Camera._project_one` (a point to its pixel and, with the
Jacobian, its six derivatives: radtan with its rational and thin-prism terms, fisheye), the same
operations in the same order. :func:`rays_radtan` is the radtan part of
:meth:`markercl.camera.Camera.rays_from_few_pixels` after OpenCV's first guess: Newton's method on
the distortion, the unit rays, the re-projection test; the same operations in the same order, so
the same rays bit for bit (``tests/test_camera_numba.py``). A camera's parameters come as one
array (``Camera._kernel_params``): :data:`CAM` floats.

Importing this module needs numba; compiled code is cached on disk.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = {"cache": True, "error_model": "python", "nogil": True}

#: a camera's parameters: fx, skew, cx, fy, cy, max_radius, then the 12 radtan coefficients
#: (k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4), or the 4 fisheye ones and zeros
CAM = 18
#: camera models (``Camera.model``)
RADTAN, FISHEYE = 0, 1


@njit(**_JIT)
def project(model: int, c: np.ndarray, x: float, y: float, z: float, jac: bool, o: np.ndarray) -> bool:
    """:meth:`markercl.camera.Camera._project_one` into ``o`` (``u, v`` and, with ``jac``, the six
    derivatives); False where the point does not project."""
    fx, sk, cx, fy, cy, max_radius = c[0], c[1], c[2], c[3], c[4], c[5]
    if model == RADTAN:
        if not z > 0.0:
            return False
        xn = x / z
        yn = y / z
        if not math.hypot(xn, yn) <= max_radius:
            return False
        k1, k2, p1, p2, k3, k4, k5, k6 = c[6], c[7], c[8], c[9], c[10], c[11], c[12], c[13]
        s1, s2, s3, s4 = c[14], c[15], c[16], c[17]
        r2 = xn * xn + yn * yn
        r4 = r2 * r2
        num = 1 + k1 * r2 + k2 * r4 + k3 * (r4 * r2)
        rational = k4 != 0.0 or k5 != 0.0 or k6 != 0.0
        den = 1.0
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
        o[0] = fx * xd + sk * yd + cx
        o[1] = fy * yd + cy
        if not jac:
            return True
        dnum = k1 + 2 * k2 * r2 + 3 * k3 * r4
        if rational:
            drad = (dnum * den - num * (k4 + 2 * k5 * r2 + 3 * k6 * r4)) / (den * den)
        else:
            drad = dnum
        a = rad + xn * drad * 2 * xn + 2 * p1 * yn + p2 * 6 * xn
        b = xn * drad * 2 * yn + 2 * p1 * xn + p2 * 2 * yn
        cc = yn * drad * 2 * xn + p1 * 2 * xn + 2 * p2 * yn
        d = rad + yn * drad * 2 * yn + p1 * 6 * yn + 2 * p2 * xn
        if prism:
            e = s1 + 2 * s2 * r2
            f = s3 + 2 * s4 * r2
            a += e * 2 * xn
            b += e * 2 * yn
            cc += f * 2 * xn
            d += f * 2 * yn
        m00, m01 = fx * a + sk * cc, fx * b + sk * d
        m10, m11 = fy * cc, fy * d
        iz = 1 / z
        ex = -x / (z * z)
        ey = -y / (z * z)
        o[2], o[3], o[4] = m00 * iz, m01 * iz, m00 * ex + m01 * ey
        o[5], o[6], o[7] = m10 * iz, m11 * iz, m10 * ex + m11 * ey
        return True
    rho = math.hypot(x, y)
    theta = math.atan2(rho, z)
    if not (theta <= max_radius and abs(x) + abs(y) + abs(z) > 0):
        return False
    k1, k2, k3, k4 = c[6], c[7], c[8], c[9]
    t2 = theta * theta
    td = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    if not jac:
        if rho < 1e-12 * max(abs(z), 1e-300):
            if not z > 0.0:
                return False
            g = 1.0 / z
        else:
            g = td / rho
        o[0] = fx * (g * x) + sk * (g * y) + cx
        o[1] = fy * (g * y) + cy
        return True
    dtd = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
    if rho < 1e-12 * max(abs(z), 1e-300):
        if not z > 0.0:
            return False
        g = 1.0 / z
        j00, j01, j02, j10, j11, j12 = g, 0.0, 0.0, 0.0, g, 0.0
    else:
        g = td / rho
        n2 = rho * rho + z * z
        rn = rho * n2
        r2 = rho * rho
        dgx = (dtd * (z * x / rn) * rho - td * (x / rho)) / r2
        dgy = (dtd * (z * y / rn) * rho - td * (y / rho)) / r2
        dgz = (dtd * (-rho / n2) * rho - td * 0.0) / r2
        j00, j01, j02 = x * dgx + g, x * dgy, x * dgz
        j10, j11, j12 = y * dgx, y * dgy + g, y * dgz
    xd, yd = g * x, g * y
    o[0] = fx * xd + sk * yd + cx
    o[1] = fy * yd + cy
    o[2], o[3], o[4] = fx * j00 + sk * j10, fx * j01 + sk * j11, fx * j02 + sk * j12
    o[5], o[6], o[7] = fy * j10, fy * j11, fy * j12
    return True


@njit(**_JIT)
def rays_radtan(
    first: np.ndarray, xy_d: np.ndarray, uv: np.ndarray, c: np.ndarray, steps: int, tol: float
) -> np.ndarray:
    """Unit rays ``(n, 3)`` of the raw pixels ``uv`` ``(n, 2)`` of a radtan camera ``c``
    (:meth:`markercl.camera.Camera.rays_from_few_pixels`): Newton's method on the distortion from
    OpenCV's first guess ``first`` ``(n, 2)`` (NaN where it had none: the distorted point ``xy_d``,
    ``(n, 2)`` normalised, is the start there), ``steps`` steps at most, then each ray re-projected.
    Empty ``(0, 3)`` where the Python code hands the pixels to ``rays_from_pixels`` (a step not
    finite, a ray outside the invertible part of the image, a round trip off by ``tol`` px or more)."""
    n = uv.shape[0]
    k1, k2, p1, p2, k3, k4, k5, k6 = c[6], c[7], c[8], c[9], c[10], c[11], c[12], c[13]
    s1, s2, s3, s4 = c[14], c[15], c[16], c[17]
    rational = k4 != 0.0 or k5 != 0.0 or k6 != 0.0
    prism = s1 != 0.0 or s2 != 0.0 or s3 != 0.0 or s4 != 0.0
    xy = np.empty((n, 2))
    for k in range(n):
        if math.isfinite(first[k, 0]) and math.isfinite(first[k, 1]):
            xy[k, 0], xy[k, 1] = first[k, 0], first[k, 1]
        else:
            xy[k, 0], xy[k, 1] = xy_d[k, 0], xy_d[k, 1]
    fail = np.empty((0, 3))
    for _ in range(steps):  # Camera._undistort_newton_one
        small = True
        for k in range(n):
            x, y = xy[k, 0], xy[k, 1]
            xt, yt = xy_d[k, 0], xy_d[k, 1]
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
            cc = y * drad * 2 * x + p1 * 2 * x + 2 * p2 * y
            d = rad + y * drad * 2 * y + p1 * 6 * y + 2 * p2 * x
            if prism:
                fx_ = fx_ + s1 * r2 + s2 * r4
                fy_ = fy_ + s3 * r2 + s4 * r4
                e = s1 + 2 * s2 * r2
                f = s3 + 2 * s4 * r2
                a, b, cc, d = a + e * 2 * x, b + e * 2 * y, cc + f * 2 * x, d + f * 2 * y
            ex, ey = fx_ - xt, fy_ - yt
            det = a * d - b * cc
            if not (math.isfinite(det) and det != 0.0):
                return fail
            sx = (d * ex - b * ey) / det
            sy = (a * ey - cc * ex) / det
            if not (math.isfinite(sx) and math.isfinite(sy)):
                return fail
            xy[k, 0], xy[k, 1] = x - sx, y - sy
            small = small and abs(sx) < 1e-15 * (1 + abs(xy[k, 0])) and abs(sy) < 1e-15 * (1 + abs(xy[k, 1]))
        if small:
            break
    rays = np.empty((n, 3))
    back = np.empty(8)
    for k in range(n):
        x, y = xy[k, 0], xy[k, 1]
        nn = math.sqrt(x * x + y * y + 1.0)
        r0, r1, r2 = x / nn, y / nn, 1.0 / nn
        ok = project(RADTAN, c, r0, r1, r2, False, back)
        if not math.hypot(x, y) <= c[5] or not ok:
            return fail
        du, dv = back[0] - uv[k, 0], back[1] - uv[k, 1]
        if not math.sqrt(du * du + dv * dv) < tol:
            return fail
        rays[k, 0], rays[k, 1], rays[k, 2] = r0, r1, r2
    return rays
