"""Rendered views of calibration boards, from a known camera, for testing.

The renderer works by inverse mapping, so lens distortion is exact: for
every sub-pixel sample it takes the calibrated ray of that sample
(:meth:`markercl.camera.Camera.rays_from_pixels`, exact to machine
precision), intersects it with the board plane and shades the board there.
Anti-aliasing is supersampling (``s x s`` samples per pixel) in which every
sample is itself box-filtered over its footprint on the board: the checker
pattern is integrated in closed form over the footprint's extent along the
board's ``x`` and ``y`` axes (the footprint comes from the differences of
neighbouring samples' board coordinates). A plain point-sampled checker
would move the rendered edges by up to half a sample, the same way in every
pixel of an edge aligned with the pixel grid; this one does not. ChArUco
markers are sampled from OpenCV's own board image, so the detector sees the
layout it expects; their edges do not define the calibration corners, the
squares (rendered analytically) do.

Image formation after that: optional Gaussian blur (``blur_px``, standard
deviation in pixels), additive Gaussian noise (``noise``, grey levels), 8-bit
quantisation.

Conventions: pixels as in ``docs/conventions.md`` (the centre of the top-left
pixel is ``(0, 0)``). A board pose ``(R_cb, t_cb)`` maps board coordinates
into the camera frame, ``X_c = R_cb @ X_b + t_cb`` (what OpenCV's ``rvec,
tvec`` of a calibration mean). Board frame and corner order:
:mod:`markercl.calibration.boards`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from markercl.calibration.boards import Board
from markercl.camera import Camera
from markercl.geometry import quat_xyzw_from_matrix, rotation_about_axis

__all__ = [
    "BoardRenderer",
    "BoardView",
    "SimulatedBoardSet",
    "PRESET_CAMERAS",
    "PRESET_POSES",
    "preset_camera",
    "random_board_poses",
    "simulate_board_views",
    "write_board_views",
]

# grey levels of the printed board and of what lies behind it
BLACK, WHITE, BACKGROUND = 25.0, 225.0, 110.0
# texture resolution for ChArUco markers (pixels per square of OpenCV's board image)
_TEXTURE_PX_PER_SQUARE = 120
_ROWS_PER_CHUNK = 64  # sample rows processed at once (bounds the memory)


def preset_camera(name: str, width: int = 800, height: int = 600) -> Camera:
    """A known camera for simulations, scaled to ``width x height``.

    ``"radtan"``: 74 x 55 degrees (92 across the diagonal), ``k1 = -0.30``,
    ``k2 = 0.09`` and small tangential terms: strong barrel distortion that
    pulls the image corners in by 21 %. ``"fisheye"``: the equidistant model,
    153 x 116 degrees (168 across the diagonal).
    """
    sx = width / 800.0
    sy = height / 600.0
    if name == "radtan":
        K = [[620.0 * sx, 0, 405.3 * sx], [0, 618.0 * sy, 297.8 * sy], [0, 0, 1]]
        dist = [-0.30, 0.09, 0.0008, -0.0005, 0.0]
    elif name == "fisheye":
        K = [[290.0 * sx, 0, 402.1 * sx], [0, 291.0 * sy, 301.4 * sy], [0, 0, 1]]
        dist = [0.03, -0.012, 0.004, -0.0008]
    else:
        raise ValueError(f"unknown preset camera {name!r}; expected one of {', '.join(PRESET_CAMERAS)}")
    return Camera(K=K, dist=dist, model=name, width=width, height=height, name=f"sim-{name}")


PRESET_CAMERAS = ("radtan", "fisheye")
# board placement that suits each preset: close to a fisheye, a tilted board bends and foreshortens
# until no detector finds it; smaller, less tilted boards keep most views detectable (measured over
# 48 views: 39 found against 31 with the radtan placement)
PRESET_POSES = {
    "radtan": {"fill": (0.35, 0.65), "tilt_deg": (10.0, 50.0)},
    "fisheye": {"fill": (0.3, 0.55), "tilt_deg": (5.0, 35.0)},
}


# --------------------------------------------------------------- filters
def _box_mean_stripes(x: np.ndarray, w: np.ndarray, period: float) -> np.ndarray:
    """Mean over ``[x - w/2, x + w/2]`` of the indicator of ``floor(x / period)`` even."""

    def F(z):  # antiderivative of the indicator
        n = np.floor(z / (2 * period))
        return n * period + np.clip(z - 2 * period * n, 0.0, period)

    point = (np.floor(x / period) % 2 == 0).astype(np.float64)
    wide = w > 1e-9 * period
    ws = np.where(wide, w, 1.0)
    mean = (F(x + ws / 2) - F(x - ws / 2)) / ws
    return np.where(wide, mean, point)


def _box_mean_interval(x: np.ndarray, w: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Mean over ``[x - w/2, x + w/2]`` of the indicator of ``[lo, hi]``."""
    point = ((x >= lo) & (x <= hi)).astype(np.float64)
    wide = w > 1e-12
    ws = np.where(wide, w, 1.0)
    mean = (np.clip(x + ws / 2, lo, hi) - np.clip(x - ws / 2, lo, hi)) / ws
    return np.where(wide, mean, point)


@dataclass(frozen=True)
class _BoardShading:
    """What the renderer needs to know about a board's appearance."""

    board: Board
    margin: float  # white border around the squares, metres
    black_even: bool  # square (i, j) (board-frame floor indices) is black iff (i + j) even
    texture: np.ndarray | None  # ChArUco: OpenCV's board image, 0..1, squares only

    @classmethod
    def of(cls, board: Board, margin: float | None = None) -> _BoardShading:
        margin = board.square if margin is None else float(margin)
        if board.kind == "checkerboard":
            return cls(board, margin, True, None)
        nx, ny = board.squares
        P = _TEXTURE_PX_PER_SQUARE
        img = board.cv_charuco_board().generateImage((nx * P, ny * P), marginSize=0, borderBits=1)
        tex = img.astype(np.float64) / 255.0
        # colour of the top-left square, sampled in the gap between marker and edge
        top_left_black = tex[P // 20, P // 20] < 0.5
        # the top-left square has floor indices (-1, -1): i + j even
        return cls(board, margin, bool(top_left_black), tex)

    def intensity(self, xb: np.ndarray, yb: np.ndarray, wx: np.ndarray, wy: np.ndarray) -> np.ndarray:
        """Grey level at board points ``(xb, yb)`` box-filtered over widths ``(wx, wy)`` (metres)."""
        b = self.board
        s = b.square
        x0, x1, y0, y1 = b.extent
        m = self.margin
        plate = _box_mean_interval(xb, wx, x0 - m, x1 + m) * _box_mean_interval(yb, wy, y0 - m, y1 + m)
        inside = _box_mean_interval(xb, wx, x0, x1) * _box_mean_interval(yb, wy, y0, y1)
        a = _box_mean_stripes(xb, wx, s)
        c = _box_mean_stripes(yb, wy, s)
        same = a * c + (1 - a) * (1 - c)  # fraction where floor(x/s) + floor(y/s) is even
        black = same if self.black_even else 1 - same
        reflect = 1.0 - black * inside
        if self.texture is not None:
            # ArUco markers: inside the marker area of a white square, OpenCV's image (nearest sample)
            tex = self.texture
            P = _TEXTURE_PX_PER_SQUARE
            ti = np.floor((xb - x0) / s * P)
            tj = np.floor((yb - y0) / s * P)
            ok = (ti >= 0) & (tj >= 0) & (ti < tex.shape[1]) & (tj < tex.shape[0])
            ti = np.where(ok, ti, 0).astype(np.intp)
            tj = np.where(ok, tj, 0).astype(np.intp)
            # position inside the square, in units of the square side
            fx = (xb - x0) / s - np.floor((xb - x0) / s)
            fy = (yb - y0) / s - np.floor((yb - y0) / s)
            half = 0.5 * b.marker / s
            in_marker = ok & (np.abs(fx - 0.5) < half) & (np.abs(fy - 0.5) < half) & (black < 0.5)
            reflect = np.where(in_marker, tex[tj, ti], reflect)
        value = BLACK + (WHITE - BLACK) * reflect
        return BACKGROUND + (value - BACKGROUND) * plate


# -------------------------------------------------------------- renderer
class BoardRenderer:
    """Renders board views for one camera; caches the camera's sample rays.

    Args:
        camera: the camera, with its image size.
        supersample: samples per pixel along each axis (``s x s`` per pixel).

    The rays of all ``(height * s) x (width * s)`` samples are computed once
    (exactly, by :meth:`Camera.rays_from_pixels`) and kept as float32
    (about 6e-8 rad, 1e-4 px at these focal lengths); every view then costs
    one ray-plane intersection per sample inside the board's bounding box.
    """

    def __init__(self, camera: Camera, supersample: int = 2):
        if camera.size is None:
            raise ValueError("the camera needs its image size (width, height) to render images")
        if int(supersample) != supersample or supersample < 1:
            raise ValueError(f"supersample must be a positive integer, got {supersample!r}")
        self.camera = camera
        self.s = int(supersample)
        self._rays: np.ndarray | None = None

    @property
    def rays(self) -> np.ndarray:
        """``(height * s, width * s, 3)`` float32 unit rays of the samples (NaN where the model cannot invert)."""
        if self._rays is None:
            w, h = self.camera.size
            s = self.s
            offs = (np.arange(s) + 0.5) / s - 0.5
            u = (np.arange(w)[:, None] + offs[None, :]).ravel()
            v = (np.arange(h)[:, None] + offs[None, :]).ravel()
            rays = np.empty((v.size, u.size, 3), dtype=np.float32)
            for r0 in range(0, v.size, 4 * _ROWS_PER_CHUNK):
                vv = v[r0 : r0 + 4 * _ROWS_PER_CHUNK]
                U, V = np.meshgrid(u, vv)
                rays[r0 : r0 + vv.size] = self.camera.rays_from_pixels(np.stack([U, V], axis=-1)).astype(np.float32)
            self._rays = rays
        return self._rays

    def board_outline_px(
        self, board: Board, R_cb: np.ndarray, t_cb: np.ndarray, margin: float | None = None, n: int = 64
    ) -> np.ndarray:
        """``(4 n, 2)`` pixels of the board plate's outline (NaN where it does not project)."""
        m = board.square if margin is None else margin
        x0, x1, y0, y1 = board.extent
        x0, x1, y0, y1 = x0 - m, x1 + m, y0 - m, y1 + m
        t = np.linspace(0.0, 1.0, n, endpoint=False)
        edges = [
            np.stack([x0 + (x1 - x0) * t, np.full(n, y0)], 1),
            np.stack([np.full(n, x1), y0 + (y1 - y0) * t], 1),
            np.stack([x1 - (x1 - x0) * t, np.full(n, y1)], 1),
            np.stack([np.full(n, x0), y1 - (y1 - y0) * t], 1),
        ]
        xy = np.concatenate(edges)
        X_b = np.concatenate([xy, np.zeros((xy.shape[0], 1))], axis=1)
        X_c = X_b @ np.asarray(R_cb, dtype=np.float64).T + np.asarray(t_cb, dtype=np.float64)
        return self.camera.pixels_from_rays(X_c)

    def render(
        self,
        board: Board,
        R_cb: np.ndarray,
        t_cb: np.ndarray,
        *,
        blur_px: float = 0.0,
        noise: float = 0.0,
        rng: np.random.Generator | None = None,
        margin: float | None = None,
    ) -> np.ndarray:
        """One 8-bit grey image ``(height, width)`` of ``board`` at pose ``(R_cb, t_cb)``.

        Args:
            board: the board.
            R_cb, t_cb: ``(3, 3)``, ``(3,)`` board pose in the camera frame.
            blur_px: standard deviation of a Gaussian blur, pixels (0: none).
            noise: standard deviation of additive Gaussian noise, grey levels.
            rng: for the noise (required when ``noise > 0``).
            margin: white border around the squares, metres (default one square).
        """
        R_cb = np.asarray(R_cb, dtype=np.float64).reshape(3, 3)
        t_cb = np.asarray(t_cb, dtype=np.float64).reshape(3)
        shading = _BoardShading.of(board, margin)
        w, h = self.camera.size
        s = self.s
        img = np.full((h, w), BACKGROUND)
        outline = self.board_outline_px(board, R_cb, t_cb, shading.margin)
        if np.all(np.isfinite(outline)):
            u0 = int(np.clip(np.floor(outline[:, 0].min()) - 2, 0, w))
            u1 = int(np.clip(np.ceil(outline[:, 0].max()) + 3, 0, w))
            v0 = int(np.clip(np.floor(outline[:, 1].min()) - 2, 0, h))
            v1 = int(np.clip(np.ceil(outline[:, 1].max()) + 3, 0, h))
        else:  # part of the plate is outside the model's domain: shade everything
            u0, u1, v0, v1 = 0, w, 0, h
        n_b = R_cb[:, 2]
        d = float(n_b @ t_cb)  # plane: n_b . X_c = d
        rays = self.rays
        # chunks of pixel rows; one extra sample row on each side for the footprint differences
        for pv0 in range(v0, v1, _ROWS_PER_CHUNK):
            pv1 = min(v1, pv0 + _ROWS_PER_CHUNK)
            r0, r1 = pv0 * s, pv1 * s
            e0, e1 = max(r0 - 1, 0), min(r1 + 1, h * s)
            ray = rays[e0:e1, u0 * s : u1 * s].astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                denom = ray @ n_b
                lam = d / denom
                hit = np.isfinite(lam) & (lam > 0)
                lam = np.where(hit, lam, np.nan)
                X_c = ray * lam[..., None]
                X_b = (X_c - t_cb) @ R_cb  # R_cb^T (X_c - t_cb), row-wise
                xb, yb = X_b[..., 0], X_b[..., 1]
                # footprint of one sample on the board: differences between neighbours
                wx = np.hypot(*_grads(xb))
                wy = np.hypot(*_grads(yb))
            ok = hit & np.isfinite(wx) & np.isfinite(wy)
            xb = np.where(ok, xb, 0.0)
            yb = np.where(ok, yb, 0.0)
            wx = np.where(ok, wx, 0.0)
            wy = np.where(ok, wy, 0.0)
            val = np.where(ok, shading.intensity(xb, yb, wx, wy), BACKGROUND)
            val = val[r0 - e0 : r0 - e0 + (r1 - r0)]
            block = val.reshape(pv1 - pv0, s, u1 - u0, s).mean(axis=(1, 3))
            img[pv0:pv1, u0:u1] = block
        if blur_px > 0:
            from scipy.ndimage import gaussian_filter

            img = gaussian_filter(img, sigma=float(blur_px), mode="nearest")
        if noise > 0:
            if rng is None:
                raise ValueError("noise > 0 needs an rng")
            img = img + rng.normal(0.0, float(noise), img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _grads(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences along both axes (one-sided at the borders); NaN propagates."""
    gy = np.empty_like(a)
    gx = np.empty_like(a)
    if a.shape[0] > 1:
        gy[1:-1] = 0.5 * (a[2:] - a[:-2])
        gy[0] = a[1] - a[0]
        gy[-1] = a[-1] - a[-2]
    else:
        gy[:] = 0.0
    if a.shape[1] > 1:
        gx[:, 1:-1] = 0.5 * (a[:, 2:] - a[:, :-2])
        gx[:, 0] = a[:, 1] - a[:, 0]
        gx[:, -1] = a[:, -1] - a[:, -2]
    else:
        gx[:] = 0.0
    return np.abs(gx), np.abs(gy)


# ----------------------------------------------------------------- poses
def random_board_poses(
    camera: Camera,
    board: Board,
    n: int,
    rng: np.random.Generator,
    *,
    fill: tuple[float, float] = (0.35, 0.65),
    tilt_deg: tuple[float, float] = (10.0, 50.0),
    margin_px: float = 8.0,
    push: bool = True,
    min_spacing_px: float = 10.0,
    max_tries: int = 2000,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` random poses ``(R_cb, t_cb)`` that keep the whole board (with its white border) in view.

    The board's diagonal spans a fraction in ``fill`` of the image diagonal
    (approximately, at the pinhole scale); it is tilted away from facing the
    camera by an angle in ``tilt_deg`` about a random in-plane axis and turned
    in its plane at random; its centre is placed on the ray through a pixel
    drawn from cell ``k mod 9`` of a 3 x 3 grid over the image, for view
    ``k``; with ``push``, a board of an outer cell is then slid towards the
    image border (bisection) as far as it stays in view, so that the views
    together cover the image, corners included. Poses whose board outline
    leaves the image (less ``margin_px``) or the lens model's domain, or
    whose squares shrink below ``min_spacing_px`` between neighbouring
    corners (a fisheye squeezes boards at the periphery until no detector
    finds them, and no one calibrating would keep such a view), are drawn
    again.
    """
    if camera.size is None:
        raise ValueError("the camera needs its image size")
    w, h = camera.size
    x0, x1, y0, y1 = board.extent
    m = board.square
    centre_b = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    diag_b = np.hypot(x1 - x0 + 2 * m, y1 - y0 + 2 * m)
    f = 0.5 * (camera.fx + camera.fy)
    diag_px = np.hypot(w, h)
    renderer = BoardRenderer(camera, 1)  # for the outline only; its ray cache is never built
    poses = []
    tries = 0
    while len(poses) < n:
        k = len(poses)
        tries += 1
        if tries > max_tries * max(n, 1):
            raise RuntimeError(
                f"could not place {n} boards in view (placed {k}); the board may be too large "
                f"for this camera: try a smaller fill"
            )
        cu, cv = (k % 9) % 3, (k % 9) // 3
        uv = np.array([(cu + rng.uniform()) * w / 3 - 0.5, (cv + rng.uniform()) * h / 3 - 0.5])
        dist = f * diag_b / (rng.uniform(*fill) * diag_px)
        spin = rotation_about_axis([0.0, 0.0, 1.0], rng.uniform(-np.pi, np.pi))
        phi = rng.uniform(0, 2 * np.pi)
        tilt = rotation_about_axis([np.cos(phi), np.sin(phi), 0.0], np.radians(rng.uniform(*tilt_deg)))
        R_cb = tilt @ spin

        def place(target):
            r = camera.rays_from_pixels(target)
            if not np.all(np.isfinite(r)):
                return None
            t = dist * r - R_cb @ centre_b  # noqa: B023
            outline = renderer.board_outline_px(board, R_cb, t)  # noqa: B023
            if not np.all(np.isfinite(outline)):
                return None
            if (
                outline[:, 0].min() < margin_px - 0.5
                or outline[:, 0].max() > w - 0.5 - margin_px
                or outline[:, 1].min() < margin_px - 0.5
                or outline[:, 1].max() > h - 0.5 - margin_px
            ):
                return None
            if min_spacing_px > 0:
                uv_c = camera.pixels_from_rays(board.object_points @ R_cb.T + t).reshape(board.rows, board.cols, 2)  # noqa: B023
                spacing = min(
                    np.linalg.norm(np.diff(uv_c, axis=0), axis=-1).min(),
                    np.linalg.norm(np.diff(uv_c, axis=1), axis=-1).min(),
                )
                if not spacing >= min_spacing_px:
                    return None
            return t

        t_cb = place(uv)
        if t_cb is None:
            continue
        # push boards of the outer cells towards the image border, as far as they stay in view
        goal = np.array([{0: -0.5, 1: uv[0], 2: w - 0.5}[cu], {0: -0.5, 1: uv[1], 2: h - 0.5}[cv]])
        if push and np.any(goal != uv):
            lo, hi = 0.0, 1.0
            for _ in range(10):
                mid = 0.5 * (lo + hi)
                t_mid = place(uv + mid * (goal - uv))
                if t_mid is None:
                    hi = mid
                else:
                    lo, t_cb = mid, t_mid
        poses.append((R_cb, t_cb))
    return poses


# ------------------------------------------------------------------ views
@dataclass(frozen=True)
class BoardView:
    """One rendered view and its ground truth.

    Attributes:
        image: ``(height, width)`` uint8.
        R_cb, t_cb: the board pose in the camera frame.
        uv_px: ``(cols * rows, 2)`` true corner pixels, in the board's corner order.
    """

    image: np.ndarray
    R_cb: np.ndarray
    t_cb: np.ndarray
    uv_px: np.ndarray


def simulate_board_views(
    camera: Camera,
    board: Board,
    n_views: int,
    seed: int,
    *,
    supersample: int = 2,
    blur_px: float = 0.7,
    noise: float = 2.0,
    fill: tuple[float, float] = (0.35, 0.65),
    tilt_deg: tuple[float, float] = (10.0, 50.0),
    renderer: BoardRenderer | None = None,
) -> list[BoardView]:
    """Render ``n_views`` views of ``board`` by ``camera`` at random poses (seeded)."""
    rng = np.random.default_rng(seed)
    renderer = renderer if renderer is not None else BoardRenderer(camera, supersample)
    if renderer.camera is not camera:
        raise ValueError("the renderer belongs to another camera")
    poses = random_board_poses(camera, board, n_views, rng, fill=fill, tilt_deg=tilt_deg)
    views = []
    for R_cb, t_cb in poses:
        img = renderer.render(board, R_cb, t_cb, blur_px=blur_px, noise=noise, rng=rng)
        uv = camera.pixels_from_rays(board.object_points @ R_cb.T + t_cb)
        views.append(BoardView(img, R_cb, t_cb, uv))
    return views


@dataclass(frozen=True)
class SimulatedBoardSet:
    """What :func:`write_board_views` wrote."""

    folder: Path
    images: tuple[Path, ...]
    camera_file: Path
    truth_file: Path
    camera: Camera
    board: Board
    views: tuple[BoardView, ...]


def write_board_views(
    out_dir: str | os.PathLike,
    camera: Camera,
    board: Board,
    n_views: int,
    seed: int,
    *,
    fmt: str = "opencv",
    supersample: int = 2,
    blur_px: float = 0.7,
    noise: float = 2.0,
    fill: tuple[float, float] = (0.35, 0.65),
    tilt_deg: tuple[float, float] = (10.0, 50.0),
) -> SimulatedBoardSet:
    """Render views and write them with their ground truth.

    Writes ``out_dir/images/view_NNN.png``, the true calibration
    ``out_dir/camera_true.yaml`` (in ``fmt``, by
    :func:`markercl.io.calibration.save_camera`) and ``out_dir/truth.yaml``
    (board, simulation settings, and per view the image, the board pose
    ``t_cb`` / ``quat_xyzw`` of ``R_cb`` and the true corner pixels).
    """
    import cv2
    import yaml

    from markercl.io.calibration import save_camera
    from markercl.io.poses import atomic_write_text

    out = Path(out_dir)
    img_dir = out / "images"
    img_dir.mkdir(parents=True, exist_ok=True)
    views = simulate_board_views(
        camera,
        board,
        n_views,
        seed,
        supersample=supersample,
        blur_px=blur_px,
        noise=noise,
        fill=fill,
        tilt_deg=tilt_deg,
    )
    paths = []
    entries = []
    for k, v in enumerate(views):
        p = img_dir / f"view_{k:03d}.png"
        ok, buf = cv2.imencode(".png", v.image)
        if not ok:
            raise RuntimeError("PNG encoding failed")
        p.write_bytes(buf.tobytes())
        paths.append(p)
        entries.append(
            {
                "image": f"images/{p.name}",
                "t_cb": [float(x) for x in v.t_cb],
                "quat_xyzw": [float(x) for x in quat_xyzw_from_matrix(v.R_cb)],
                "corners_uv_px": [[float(a), float(b)] for a, b in v.uv_px],
            }
        )
    cam_file = save_camera(camera, out / "camera_true.yaml", fmt)
    doc = {
        "description": "markercl simulate-board: rendered calibration board views and their ground truth",
        "conventions": "X_c = R_cb X_b + t_cb (board pose in the camera frame); pixels: centre of the "
        "top-left pixel is (0, 0); corners in the board's row-major order",
        "camera_file": cam_file.name,
        "board": board.to_dict(),
        "settings": {
            "views": n_views,
            "seed": seed,
            "supersample": supersample,
            "blur_px": blur_px,
            "noise": noise,
            "fill": list(fill),
            "tilt_deg": list(tilt_deg),
        },
        "views": entries,
    }
    truth = atomic_write_text(out / "truth.yaml", yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return SimulatedBoardSet(out, tuple(paths), cam_file, Path(truth), camera, board, tuple(views))
