"""Image formation for simulated LED images: spots, sensor noise, distractors.

This module turns a list of light spots (exact sub-pixel centres, blur,
brightness, colour) into an 8- or 16-bit grey or BGR image, the way a
low-exposure consumer camera (the paper's Logitech C905, Dugas et al.
Section 4: "we adjusted the cameras' gain and exposure time so that only the
LED markers were visible") records them. It knows nothing about rigs or
poses: :mod:`markercl.sim.scene` decides where the spots are.

Units and conventions
---------------------
* Pixel coordinates are raw (distorted) image coordinates with OpenCV's
  origin: the *centre* of the top-left pixel is ``(0, 0)``, ``u`` right,
  ``v`` down (``docs/conventions.md``). Pixel ``(i, j)`` (row ``v = i``,
  column ``u = j``) covers ``[j - 0.5, j + 0.5] x [i - 0.5, i + 0.5]``.
* Intensities are in **full-scale units**: ``1.0`` is the sensor's full
  well (the saturation level, the largest digital value). A spot's
  ``flux`` is its integrated signal, full-scale units times pixels; its
  ``peak`` (the value at the centre of the continuous profile) is
  ``flux / (2 pi sigma_major sigma_minor)``.

Image formation model (in this order)
-------------------------------------
1. *Expected signal* ``E`` (:func:`render_signal`): background plus the
   sum of the spots. Each spot is an elliptical Gaussian **integrated over
   each pixel's area**, so that the intensity-weighted centroid of an
   isolated, noise-free spot equals its centre (to ~1e-5 px for
   ``sigma >= 0.7 px``; the residual is the pixel-binning bias
   ``~exp(-2 pi^2 sigma^2) / pi``). Axis-aligned spots are integrated exactly
   with differences of ``erf``; rotated ones by supersampling. Hot pixels
   (a fixed pattern per camera) add their level.
2. *Blooming* (optional): a fraction ``bloom`` of the charge above full well
   spills along the column, decaying as ``exp(-|dv| / bloom_length_px)``;
   or (``column_bloom``) fills the neighbouring pixels of the column up to
   the full well, as a CCD's blooming streak.
3. *Shot noise*: ``E * full_well_e`` electrons, Poisson.
4. *Saturation*: electrons clip at the full well.
5. *Read noise*: Gaussian, ``read_noise`` full-scale units (std), then the
   black level is added and the ADC clips to ``[0, 1]``.
6. *Tone curve* (optional): ``x ** (1 / gamma)``.
7. *Quantisation* to ``bit_depth`` bits (``round(x * (2**bits - 1))``),
   ``uint8`` or ``uint16``; ``bit_depth=None`` returns the float image.
8. *JPEG* (optional): baseline JPEG at a quality, 4:2:0 chroma for colour
   (8 x 8 blocks of luma, 16 x 16 for chroma), decoded again.

Extended sources (real LEDs): a spot may be drawn as an emitting disc or
ellipse (an LED behind its diffuser) convolved with a motion streak, a
defocus disc and the optics' Gaussian, plus a faint Moffat halo (glare),
on a supersampled grid, exactly point-symmetric about its centre
(:func:`_extended_parts`); with enough exposure its core clips at the full
well into a plateau. Blooming may also fill the column above and below a
clipped plateau with charge, up to the full well (``column_bloom``).

Colour images are BGR (OpenCV's order); each spot's ``color_bgr`` (a triple
with maximum 1) scales its flux per channel, and noise is independent per
channel. In grey images the colour is ignored (the spot contributes its
``flux``).

Public API
----------
``Spots``                 a batch of spots (frozen; arrays, batch first)
``SensorNoise``           shot + read noise and black level
``HotPixels``             a fixed pattern of hot pixels
``render_signal(...)``    noise-free expected signal, float64, unclipped
``render_image(...)``     the full model above, 8/16-bit or float
``random_distractors(...)``  reflections, lamps, small blobs (as ``Spots``)
``quantize(...)``         float full-scale image to uint8/uint16
``compress_jpeg(...)``    a JPEG file's bytes and the decoded image

Everything is deterministic given the ``rng`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.ndimage import convolve1d
from scipy.special import erf

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

__all__ = [
    "Spots",
    "SensorNoise",
    "HotPixels",
    "render_signal",
    "render_image",
    "random_distractors",
    "quantize",
    "compress_jpeg",
    "DISTRACTOR_KINDS",
    "WINDOW_SIGMAS",
]

# Each spot is drawn in a window of +-WINDOW_SIGMAS * sigma_major (+2 px)
# around its centre; the Gaussian beyond holds < 1e-11 of its flux.
WINDOW_SIGMAS = 7.0
# Below this minor sigma a rotated spot is supersampled; at or above it,
# point sampling at pixel centres is already exact to ~exp(-2 pi^2 s^2).
_SUPERSAMPLE_BELOW_PX = 2.5
_MAX_SUPERSAMPLE = 8

DISTRACTOR_KINDS = ("reflection", "lamp", "blob")
# the extended-source fields of Spots (besides disc_px) and their "off" values
_EXTENDED_DEFAULTS = {
    "motion_px": 0.0,
    "motion_angle": 0.0,
    "defocus_px": 0.0,
    "halo_fraction": 0.0,
    "halo_px": 1.0,
    "halo_beta": 2.0,
}


def _as_1d(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    a = a.reshape(-1)
    if a.size != n:
        raise ValueError(f"{name}: expected a scalar or {n} values, got shape {np.shape(x)}")
    return a


def _as_sigma(x, n: int) -> np.ndarray:
    """Sigmas as ``(n, 2)``: a scalar, ``(n,)`` (round spots) or ``(n, 2)`` / ``(1, 2)`` (major, minor)."""
    s = np.asarray(x, dtype=np.float64)
    if s.ndim == 0:
        return np.full((n, 2), float(s))
    if s.ndim == 1 and s.size == n:
        return np.stack([s, s], axis=1)
    try:
        return np.broadcast_to(s, (n, 2)).astype(np.float64)
    except ValueError:
        raise ValueError(f"sigma_px: expected a scalar, ({n},) or ({n}, 2), got shape {s.shape}") from None


@dataclass(frozen=True, eq=False)
class Spots:
    """A batch of ``N`` light spots to draw into one image.

    Attributes:
        uv_px: ``(N, 2)`` exact sub-pixel centres, raw distorted pixels
            (origin at the centre of the top-left pixel).
        sigma_px: ``(N, 2)`` Gaussian standard deviations along the spot's
            major and minor axes, pixels (> 0).
        flux: ``(N,)`` integrated signal, full-scale units x pixels (>= 0).
        angle: ``(N,)`` direction of the first sigma axis, radians from the
            ``u`` axis towards ``v`` (0 = axis-aligned).
        color_bgr: ``(N, 3)`` relative channel response in BGR order,
            maximum 1 (ignored in grey images).
        label: ``(N,)`` free text per spot (``"A.L"``, ``"lamp"``, ...), for
            bookkeeping only.
        disc_px: ``(N, 2)`` diameters (px) of the emitting surface along the
            spot's first axis (``angle``) and across it: an LED behind a
            diffuser is a uniformly bright disc or ellipse, which the optics'
            Gaussian (``sigma_px``, then round: its mean) blurs. ``0`` (the
            default): a point source, the Gaussian alone.
        motion_px: ``(N,)`` length (px) of a straight motion streak during
            the exposure, at constant speed and brightness (``0``: none).
        motion_angle: ``(N,)`` its direction, radians from ``u`` towards ``v``.
        defocus_px: ``(N,)`` radius (px) of the defocus disc (pillbox) the
            spot is also blurred by (``0``: none).
        halo_fraction: ``(N,)`` fraction of the flux scattered into a faint,
            wide halo (lens glare, diffuser scatter), ``0..1``.
        halo_px: ``(N,)`` core radius (px) of the halo's Moffat profile
            ``(1 + r^2 / halo_px^2)^-halo_beta``.
        halo_beta: ``(N,)`` its power (``> 1``; 1.5 has long ``r^-3`` wings).

    Build with :meth:`make` (broadcasts scalars, accepts ``peak`` instead of
    ``flux``) and join with :meth:`concat`. A spot with any of the extended
    fields set is drawn by :func:`_extended_patch` (supersampled), the others
    as exact pixel integrals of a Gaussian.
    """

    uv_px: np.ndarray
    sigma_px: np.ndarray
    flux: np.ndarray
    angle: np.ndarray
    color_bgr: np.ndarray
    label: tuple = field(default=())
    disc_px: np.ndarray | None = None
    motion_px: np.ndarray | None = None
    motion_angle: np.ndarray | None = None
    defocus_px: np.ndarray | None = None
    halo_fraction: np.ndarray | None = None
    halo_px: np.ndarray | None = None
    halo_beta: np.ndarray | None = None

    def __post_init__(self):
        uv = np.asarray(self.uv_px, dtype=np.float64).reshape(-1, 2)
        n = uv.shape[0]
        sig = _as_sigma(self.sigma_px, n)
        flux = _as_1d(self.flux, n, "flux")
        angle = _as_1d(self.angle, n, "angle")
        try:
            col = np.broadcast_to(np.asarray(self.color_bgr, dtype=np.float64), (n, 3))
        except ValueError:
            raise ValueError(f"color_bgr: expected (3,) or ({n}, 3), got shape {np.shape(self.color_bgr)}") from None
        if not (
            np.all(np.isfinite(uv))
            and np.all(np.isfinite(sig))
            and np.all(np.isfinite(flux))
            and np.all(np.isfinite(angle))
            and np.all(np.isfinite(col))
        ):
            raise ValueError("Spots: all values must be finite (drop spots that do not project)")
        if np.any(sig <= 0):
            raise ValueError(f"Spots: sigma_px must be > 0, got min {sig.min()}")
        if np.any(flux < 0):
            raise ValueError("Spots: flux must be >= 0")
        if np.any(col < 0):
            raise ValueError("Spots: color_bgr must be >= 0")
        label = tuple(self.label) if len(self.label) else ("",) * n
        if len(label) != n:
            raise ValueError(f"Spots: {len(label)} labels for {n} spots")
        disc = _as_sigma(0.0 if self.disc_px is None else self.disc_px, n)
        ext = {}
        for name, default in _EXTENDED_DEFAULTS.items():
            v = getattr(self, name)
            ext[name] = _as_1d(default if v is None else v, n, name)
        if not (np.all(np.isfinite(disc)) and all(np.all(np.isfinite(a)) for a in ext.values())):
            raise ValueError("Spots: all values must be finite")
        if np.any(disc < 0) or np.any(ext["motion_px"] < 0) or np.any(ext["defocus_px"] < 0):
            raise ValueError("Spots: disc_px, motion_px and defocus_px must be >= 0")
        hf = ext["halo_fraction"]
        if np.any(hf < 0) or np.any(hf > 1):
            raise ValueError("Spots: halo_fraction must be in [0, 1]")
        if np.any((hf > 0) & ((ext["halo_px"] <= 0) | (ext["halo_beta"] <= 1))):
            raise ValueError("Spots: a halo needs halo_px > 0 and halo_beta > 1")
        for name, a in (
            ("uv_px", uv),
            ("sigma_px", sig),
            ("flux", flux),
            ("angle", angle),
            ("color_bgr", col),
            ("disc_px", disc),
            *ext.items(),
        ):
            a = np.array(a)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "label", label)

    @property
    def extended(self) -> np.ndarray:
        """``(N,)`` bool: drawn as an extended source (a disc, a streak, defocus or a halo)."""
        return (
            np.any(self.disc_px > 0, axis=1) | (self.motion_px > 0) | (self.defocus_px > 0) | (self.halo_fraction > 0)
        )

    def __len__(self) -> int:
        return self.uv_px.shape[0]

    @property
    def peak(self) -> np.ndarray:
        """``(N,)`` peak of the continuous profile, full-scale units."""
        return self.flux / (2 * np.pi * self.sigma_px[:, 0] * self.sigma_px[:, 1])

    @classmethod
    def make(
        cls,
        uv_px: ArrayLike,
        sigma_px: ArrayLike = 1.0,
        *,
        flux: ArrayLike | None = None,
        peak: ArrayLike | None = None,
        angle: ArrayLike = 0.0,
        color_bgr: ArrayLike = (1.0, 1.0, 1.0),
        label: Sequence[str] = (),
        **extended: ArrayLike,
    ) -> Spots:
        """Spots from broadcastable inputs.

        Args:
            uv_px: ``(N, 2)`` centres (or ``(2,)`` for one spot).
            sigma_px: scalar, ``(N,)`` (round spots), ``(N, 2)`` or
                ``(1, 2)`` (major, minor). A 1-D array always means one
                round sigma per spot.
            flux: ``(N,)`` or scalar integrated signal; or give
            peak: ``(N,)`` or scalar peak value instead (full-scale units).
            angle: radians, scalar or ``(N,)``.
            color_bgr: ``(3,)`` or ``(N, 3)``.
            label: ``N`` strings or empty.
            **extended: ``disc_px``, ``motion_px``, ``motion_angle``,
                ``defocus_px``, ``halo_fraction``, ``halo_px``, ``halo_beta``
                (see the class), scalars or per spot. With ``peak``, the peak
                is that of the Gaussian alone (the flux is
                ``peak * 2 pi sigma_major sigma_minor`` whatever the shape).
        """
        unknown = set(extended) - set(_EXTENDED_DEFAULTS) - {"disc_px"}
        if unknown:
            raise TypeError(f"Spots.make: unknown arguments {sorted(unknown)}")
        uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
        n = uv.shape[0]
        s = _as_sigma(sigma_px, n)
        if (flux is None) == (peak is None):
            raise ValueError("Spots.make: give exactly one of flux and peak")
        if flux is None:
            flux = _as_1d(peak, n, "peak") * 2 * np.pi * s[:, 0] * s[:, 1]
        return cls(
            uv_px=uv,
            sigma_px=s,
            flux=_as_1d(flux, n, "flux"),
            angle=_as_1d(angle, n, "angle"),
            color_bgr=color_bgr,
            label=tuple(label),
            **extended,
        )

    @classmethod
    def empty(cls) -> Spots:
        """No spots (every array with 0 rows)."""
        return cls(
            uv_px=np.zeros((0, 2)),
            sigma_px=np.ones((0, 2)),
            flux=np.zeros(0),
            angle=np.zeros(0),
            color_bgr=np.ones((0, 3)),
            label=(),
        )

    @classmethod
    def concat(cls, *parts: Spots) -> Spots:
        """The spots of all ``parts`` in order (None and empty parts skipped)."""
        parts = [p for p in parts if p is not None and len(p)]
        if not parts:
            return cls.empty()
        return cls(
            uv_px=np.concatenate([p.uv_px for p in parts]),
            sigma_px=np.concatenate([p.sigma_px for p in parts]),
            flux=np.concatenate([p.flux for p in parts]),
            angle=np.concatenate([p.angle for p in parts]),
            color_bgr=np.concatenate([p.color_bgr for p in parts]),
            label=sum((p.label for p in parts), ()),
            disc_px=np.concatenate([p.disc_px for p in parts]),
            **{name: np.concatenate([getattr(p, name) for p in parts]) for name in _EXTENDED_DEFAULTS},
        )


@dataclass(frozen=True)
class SensorNoise:
    """Sensor noise and offsets.

    Attributes:
        full_well_e: electrons at full scale; shot noise is Poisson on
            ``signal * full_well_e``. ``0`` or ``inf`` disables shot noise.
        read_noise: standard deviation of the Gaussian read noise, in
            full-scale units (``2 / 255`` is 2 grey levels at 8 bits).
        black_level: offset added after the read noise (full-scale units).
    """

    full_well_e: float = 4000.0
    read_noise: float = 1.5 / 255.0
    black_level: float = 2.0 / 255.0

    def __post_init__(self):
        if not (self.full_well_e >= 0):
            raise ValueError(f"full_well_e must be >= 0, got {self.full_well_e}")
        if not (self.read_noise >= 0 and math.isfinite(self.read_noise)):
            raise ValueError(f"read_noise must be a finite number >= 0, got {self.read_noise}")
        if not (0 <= self.black_level < 1):
            raise ValueError(f"black_level must be in [0, 1), got {self.black_level}")


@dataclass(frozen=True, eq=False)
class HotPixels:
    """A fixed pattern of hot pixels (the same for every image of a camera).

    Attributes:
        ij: ``(K, 2)`` integer ``(row, column)`` = ``(v, u)`` positions.
        level: ``(K,)`` added signal, full-scale units.
    """

    ij: np.ndarray
    level: np.ndarray

    @classmethod
    def random(
        cls,
        width: int,
        height: int,
        count: int,
        rng: np.random.Generator,
        level_range: tuple[float, float] = (0.15, 1.0),
    ) -> HotPixels:
        """``count`` distinct hot pixels, levels uniform in ``level_range``."""
        count = int(count)
        if count < 0 or count > width * height:
            raise ValueError(f"hot pixel count must be in [0, {width * height}], got {count}")
        flat = rng.choice(width * height, size=count, replace=False) if count else np.zeros(0, dtype=np.int64)
        ij = np.stack([flat // width, flat % width], axis=1).astype(np.int64)
        level = rng.uniform(level_range[0], level_range[1], size=count)
        return cls(ij=ij, level=level)


# ------------------------------------------------------------------ signal
def _spot_window(u: float, v: float, s_major: float, width: int, height: int):
    r = WINDOW_SIGMAS * s_major + 2.0
    j0 = max(int(math.floor(u - r)), 0)
    j1 = min(int(math.ceil(u + r)), width - 1)
    i0 = max(int(math.floor(v - r)), 0)
    i1 = min(int(math.ceil(v + r)), height - 1)
    if j0 > j1 or i0 > i1:
        return None
    return i0, i1, j0, j1


def _axis_aligned(u, v, sx, sy, i0, i1, j0, j1) -> np.ndarray:
    """Exact pixel integrals of a unit-flux axis-aligned Gaussian, ``(rows, cols)``."""
    xs = np.arange(j0, j1 + 2, dtype=np.float64) - 0.5  # pixel edges
    ys = np.arange(i0, i1 + 2, dtype=np.float64) - 0.5
    cx = 0.5 * erf((xs - u) / (math.sqrt(2.0) * sx))
    cy = 0.5 * erf((ys - v) / (math.sqrt(2.0) * sy))
    return np.outer(np.diff(cy), np.diff(cx))


def _rotated(u, v, s1, s2, angle, i0, i1, j0, j1) -> np.ndarray:
    """Unit-flux rotated Gaussian averaged over each pixel by supersampling, ``(rows, cols)``."""
    n = 1 if s2 >= _SUPERSAMPLE_BELOW_PX else min(_MAX_SUPERSAMPLE, max(2, int(math.ceil(4.0 / s2))))
    off = (np.arange(n) + 0.5) / n - 0.5
    xs = (np.arange(j0, j1 + 1, dtype=np.float64)[:, None] + off[None, :]).reshape(-1) - u
    ys = (np.arange(i0, i1 + 1, dtype=np.float64)[:, None] + off[None, :]).reshape(-1) - v
    c, s = math.cos(angle), math.sin(angle)
    X = xs[None, :]
    Y = ys[:, None]
    a = c * X + s * Y  # along the major axis
    b = -s * X + c * Y
    g = np.exp(-0.5 * ((a / s1) ** 2 + (b / s2) ** 2)) / (2 * np.pi * s1 * s2)
    g = g.reshape(i1 - i0 + 1, n, j1 - j0 + 1, n).mean(axis=(1, 3))
    return g


def render_signal(
    width: int,
    height: int,
    spots: Spots,
    *,
    background: ArrayLike = 0.0,
    color: bool = False,
    hot_pixels: HotPixels | None = None,
) -> np.ndarray:
    """Noise-free expected signal: background + pixel-integrated spots + hot pixels.

    Args:
        width, height: image size in pixels.
        spots: the spots (centres anywhere; parts outside the image are cut).
        background: scalar, ``(3,)`` (BGR, colour only), ``(H, W)`` or
            ``(H, W, 3)`` array, full-scale units.
        color: BGR ``(H, W, 3)`` instead of grey ``(H, W)``.
        hot_pixels: fixed-pattern hot pixels to add.

    Returns:
        float64 ``(H, W)`` or ``(H, W, 3)``, full-scale units, NOT clipped
        (values above 1 are charge beyond the full well).
    """
    width, height = _check_size(width, height)
    shape = (height, width, 3) if color else (height, width)
    img = np.zeros(shape, dtype=np.float64)
    bg = np.asarray(background, dtype=np.float64)
    if color and bg.shape == (3,):
        img += bg[None, None, :]
    else:
        try:
            img += np.broadcast_to(bg, shape) if bg.ndim != 2 or not color else bg[:, :, None]
        except ValueError:
            raise ValueError(
                f"background: expected a scalar, (3,), {shape[:2]} or {shape} array, got shape {bg.shape}"
            ) from None
    if not isinstance(spots, Spots):
        raise TypeError("spots must be a markercl.sim.render.Spots (use Spots.make)")
    extended = spots.extended
    for k in range(len(spots)):
        u, v = spots.uv_px[k]
        s1, s2 = spots.sigma_px[k]
        if extended[k]:
            if spots.flux[k] > 0:
                for patch, (i0, i1, j0, j1) in _extended_parts(spots, k, width, height):
                    if color:
                        img[i0:i1, j0:j1, :] += patch[:, :, None] * spots.color_bgr[k][None, None, :]
                    else:
                        img[i0:i1, j0:j1] += patch
            continue
        w = _spot_window(u, v, max(s1, s2), width, height)
        if w is None or spots.flux[k] == 0:
            continue
        i0, i1, j0, j1 = w
        ang = float(spots.angle[k]) % np.pi
        if ang < 1e-12 or abs(ang - np.pi) < 1e-12:
            patch = _axis_aligned(u, v, s1, s2, i0, i1, j0, j1)
        elif abs(ang - np.pi / 2) < 1e-12:
            patch = _axis_aligned(u, v, s2, s1, i0, i1, j0, j1)
        else:
            patch = _rotated(u, v, s1, s2, ang, i0, i1, j0, j1)
        patch = patch * spots.flux[k]
        if color:
            img[i0 : i1 + 1, j0 : j1 + 1, :] += patch[:, :, None] * spots.color_bgr[k][None, None, :]
        else:
            img[i0 : i1 + 1, j0 : j1 + 1] += patch
    if hot_pixels is not None and len(hot_pixels.level):
        ij = np.asarray(hot_pixels.ij, dtype=np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < height) & (ij[:, 1] >= 0) & (ij[:, 1] < width)
        if color:
            img[ij[ok, 0], ij[ok, 1], :] += np.asarray(hot_pixels.level)[ok, None]
        else:
            img[ij[ok, 0], ij[ok, 1]] += np.asarray(hot_pixels.level)[ok]
    return img


# ------------------------------------------------------------------ extended sources
def _supersampling(sigma: float) -> int:
    """Sub-pixels per pixel side for an extended source whose sharpest detail is the PSF ``sigma``."""
    return 8 if sigma < 0.8 else 6 if sigma < 1.5 else 4


def _symmetric_disc(half: int, a: float, b: float, angle: float) -> np.ndarray:
    """``(2 half + 1)^2`` coverage of an ellipse of semi-axes ``a``, ``b`` (fine pixels) centred on the
    middle sample, its first axis at ``angle``: 1 inside, 0 outside, a linear ramp one sample wide at the
    edge (point-symmetric about the centre, so its discrete centroid is the centre exactly)."""
    t = np.arange(-half, half + 1, dtype=np.float64)
    X, Y = t[None, :], t[:, None]
    ca, sa = math.cos(angle), math.sin(angle)
    p, q = ca * X + sa * Y, -sa * X + ca * Y
    r = np.hypot(p, q)
    rho = np.sqrt((p / a) ** 2 + (q / b) ** 2)
    # distance to the edge along the ray from the centre: the edge's radius r / rho, less r
    r_edge = np.where(rho > 0, r / np.maximum(rho, 1e-300), min(a, b))
    return np.clip(0.5 + r_edge - r, 0.0, 1.0)


def _line_kernel(length: float, angle: float) -> np.ndarray:
    """Normalised point-symmetric kernel of a straight segment ``length`` fine pixels long at ``angle``:
    samples every 0.25 fine pixel, splatted bilinearly."""
    half = int(math.ceil(0.5 * length)) + 1
    k = np.zeros((2 * half + 1, 2 * half + 1))
    n = max(2, int(math.ceil(4 * length)) + 1)
    t = (np.arange(n) + 0.5) / n - 0.5  # midpoints, symmetric about 0
    x, y = half + t * length * math.cos(angle), half + t * length * math.sin(angle)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            np.add.at(k, (y0 + dy, x0 + dx), wx * wy)
    return (k + k[::-1, ::-1]) / (2.0 * k.sum())


def _shift_bilinear(a: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """``a`` moved by ``(dx, dy)`` samples (``|d| <= 1``) by linear interpolation, one sample of margin
    added on each side; the first moment moves by exactly ``(dx, dy)``."""
    out = np.zeros((a.shape[0] + 2, a.shape[1] + 2))
    for oy, wy in ((0, 1.0 - abs(dy)), (int(math.copysign(1, dy)), abs(dy))):
        for ox, wx in ((0, 1.0 - abs(dx)), (int(math.copysign(1, dx)), abs(dx))):
            if wx * wy:
                out[1 + oy : 1 + oy + a.shape[0], 1 + ox : 1 + ox + a.shape[1]] += wx * wy * a
    return out


def _extended_core(spots: Spots, k: int) -> tuple[np.ndarray, int, int, float, float]:
    """The core of extended spot ``k`` (emitter disc, motion streak, defocus disc, Gaussian PSF) on a
    fine grid of ``s`` samples per pixel, normalised to unit sum and exactly point-symmetric about its
    middle sample (the caller moves it to the exact centre).

    Returns ``(core, s, half)``: the ``(2 half + 1)^2`` fine array, centred on its middle sample, and
    the supersampling ``s``.
    """
    import cv2

    sigma = float(np.sqrt(spots.sigma_px[k, 0] * spots.sigma_px[k, 1]))
    s = _supersampling(sigma)
    a, b = 0.5 * spots.disc_px[k]
    L, phi = float(spots.motion_px[k]), float(spots.motion_angle[k])
    rd = float(spots.defocus_px[k])
    reach = max(a, b) + 0.5 * L + rd + WINDOW_SIGMAS * sigma + 1.0
    half = int(math.ceil(reach * s)) + 1
    if a > 0 and b > 0:
        core = _symmetric_disc(half, a * s, b * s, float(spots.angle[k]))
    else:
        core = np.zeros((2 * half + 1, 2 * half + 1))
        core[half, half] = 1.0
    core = core.astype(np.float32)
    for kern in (
        _line_kernel(L * s, phi) if L > 0 else None,
        _symmetric_disc(int(math.ceil(rd * s)) + 1, rd * s, rd * s, 0.0) if rd > 0 else None,
    ):
        if kern is not None:
            kern = (kern / kern.sum()).astype(np.float32)
            core = cv2.filter2D(core, -1, kern, borderType=cv2.BORDER_CONSTANT)
    ks = 2 * int(math.ceil(4.5 * sigma * s)) + 1
    core = cv2.GaussianBlur(core, (ks, ks), sigma * s, borderType=cv2.BORDER_CONSTANT).astype(np.float64)
    core = 0.5 * (core + core[::-1, ::-1])  # exactly point-symmetric (float32 filtering rounds)
    return core / core.sum(), s, half


def _extended_parts(spots: Spots, k: int, width: int, height: int):
    """``(patch, (i0, i1, j0, j1))`` pieces of extended spot ``k`` (the core, the halo) cut to the image,
    each pixel-integrated, together holding the spot's flux (less what falls outside the image)."""
    u, v = spots.uv_px[k]
    flux = float(spots.flux[k])
    hf = float(spots.halo_fraction[k])
    out = []
    if hf < 1.0:
        core, s, half = _extended_core(spots, k)
        # fine samples of pixel j sit at j - 1/2 + (q + 1/2) / s; the one nearest the centre, and the offset
        qx = math.floor(u * s + 0.5 * s - 0.5 + 0.5)
        qy = math.floor(v * s + 0.5 * s - 0.5 + 0.5)
        dx = u * s + 0.5 * s - 0.5 - qx
        dy = v * s + 0.5 * s - 0.5 - qy
        fine = _shift_bilinear(core, dx, dy)  # first sample at fine index (qx - half - 1, qy - half - 1)
        fx0, fy0 = qx - half - 1, qy - half - 1
        # pad to whole pixels and bin
        px0, py0 = fx0 // s, fy0 // s
        ox, oy = fx0 - px0 * s, fy0 - py0 * s
        nw = -(-(ox + fine.shape[1]) // s)
        nh = -(-(oy + fine.shape[0]) // s)
        grid = np.zeros((nh * s, nw * s))
        grid[oy : oy + fine.shape[0], ox : ox + fine.shape[1]] = fine
        pix = grid.reshape(nh, s, nw, s).sum(axis=(1, 3)) * (flux * (1.0 - hf))
        out.append(_cut(pix, py0, px0, width, height))
    if hf > 0.0:
        out.append(_cut(*_halo(u, v, float(spots.halo_px[k]), float(spots.halo_beta[k]), flux * hf), width, height))
    return [p for p in out if p is not None]


def _halo(u: float, v: float, r0: float, beta: float, flux: float):
    """A Moffat halo ``(1 + r^2 / r0^2)^-beta`` of ``flux``, cut where it falls below 1e-4 of its peak (a
    circle about the centre), sampled 3 x 3 per pixel; ``(patch, i0, j0)``."""
    R = r0 * math.sqrt(1e-4 ** (-1.0 / beta) - 1.0)
    i0, j0 = int(math.floor(v - R)), int(math.floor(u - R))
    n, m = int(math.ceil(v + R)) - i0 + 1, int(math.ceil(u + R)) - j0 + 1
    off = (np.arange(3) + 0.5) / 3 - 0.5
    xs = (j0 + np.arange(m)[:, None] + off[None, :]).reshape(-1) - u
    ys = (i0 + np.arange(n)[:, None] + off[None, :]).reshape(-1) - v
    r2 = xs[None, :] ** 2 + ys[:, None] ** 2
    g = np.where(r2 <= R * R, (1.0 + r2 / (r0 * r0)) ** (-beta), 0.0)
    g = g.reshape(n, 3, m, 3).mean(axis=(1, 3))
    return g * (flux / g.sum()), i0, j0


def _cut(patch: np.ndarray, i0: int, j0: int, width: int, height: int):
    """``(patch, (i0, i1, j0, j1))`` of the part of ``patch`` (first pixel ``(i0, j0)``) inside the image."""
    a0, b0 = max(i0, 0), max(j0, 0)
    a1, b1 = min(i0 + patch.shape[0], height), min(j0 + patch.shape[1], width)
    if a1 <= a0 or b1 <= b0:
        return None
    return patch[a0 - i0 : a1 - i0, b0 - j0 : b1 - j0], (a0, a1, b0, b1)


def _check_size(width, height) -> tuple[int, int]:
    if int(width) != width or int(height) != height or width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive integers, got {width}x{height}")
    return int(width), int(height)


def _bloom(signal: np.ndarray, fraction: float, length_px: float) -> np.ndarray:
    """Spill ``fraction`` of the charge above full well along columns (axis 0)."""
    excess = np.maximum(signal - 1.0, 0.0)
    if not np.any(excess):
        return signal
    half = max(1, int(math.ceil(4 * length_px)))
    d = np.arange(-half, half + 1, dtype=np.float64)
    k = np.exp(-np.abs(d) / length_px)
    k[half] = 0.0
    k /= k.sum()
    return signal + fraction * convolve1d(excess, k, axis=0, mode="constant", cval=0.0)


def _column_bloom(signal: np.ndarray, fraction: float, up: float) -> np.ndarray:
    """Charge above the full well spilt along the columns, filling the neighbouring pixels up to it.

    In each column, each run of over-full pixels is clipped at the full well
    and ``fraction`` of its excess charge (the rest is drained by the
    anti-blooming structure) flows out of the run's ends, ``up`` of it towards
    the top, ``1 - up`` towards the bottom, each pixel taking what it can
    hold before passing the rest on (charge is conserved; what reaches the
    sensor's edge is lost). A colour image blooms per channel.
    """
    if signal.ndim == 3:
        return np.stack([_column_bloom(signal[:, :, ch], fraction, up) for ch in range(signal.shape[2])], axis=2)
    out = np.array(signal, dtype=np.float64)
    for j in np.flatnonzero((out > 1.0).any(axis=0)).tolist():
        col = out[:, j]
        idx = np.flatnonzero(col > 1.0)
        cut = np.flatnonzero(np.diff(idx) > 1)
        for a, b in zip(np.r_[idx[0], idx[cut + 1]].tolist(), np.r_[idx[cut], idx[-1]].tolist()):
            excess = float(np.sum(col[a : b + 1] - 1.0)) * fraction
            col[a : b + 1] = np.minimum(col[a : b + 1], 1.0)
            for share, seq in (
                (up * excess, np.arange(a - 1, -1, -1)),
                ((1.0 - up) * excess, np.arange(b + 1, col.size)),
            ):
                if share <= 0 or seq.size == 0:
                    continue
                room = np.maximum(1.0 - col[seq], 0.0)
                filled = np.cumsum(room)
                n_full = int(np.searchsorted(filled, share))
                col[seq[:n_full]] = np.maximum(col[seq[:n_full]], 1.0)
                if n_full < seq.size:
                    col[seq[n_full]] += share - (float(filled[n_full - 1]) if n_full else 0.0)
    return out


def compress_jpeg(image: np.ndarray, quality: int, chroma: str = "420") -> tuple[bytes, np.ndarray]:
    """A baseline JPEG of an 8-bit image, and the image a decoder gets back from it.

    Args:
        image: ``(H, W)`` grey or ``(H, W, 3)`` BGR ``uint8``.
        quality: the libjpeg quality, 1-100 (webcams and MJPEG streams: 60-95).
        chroma: chroma subsampling of colour images, ``420`` (half resolution in
            both directions, as cameras and MJPEG streams write), ``422`` or ``444``.

    Returns:
        ``(data, decoded)``: the file's bytes and the decoded ``uint8`` image
        (OpenCV's libjpeg, as :func:`markercl.frames.read_image` reads it).
    """
    import cv2

    if image.dtype != np.uint8:
        raise ValueError(f"JPEG needs 8-bit images, got {image.dtype}")
    if not 1 <= int(quality) <= 100:
        raise ValueError(f"JPEG quality must be 1-100, got {quality!r}")
    factors = {
        "420": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420,
        "422": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422,
        "444": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444,
    }
    if chroma not in factors:
        raise ValueError(f"JPEG chroma subsampling must be one of {tuple(factors)}, got {chroma!r}")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    if image.ndim == 3:
        params += [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, factors[chroma]]
    ok, buf = cv2.imencode(".jpg", image, params)
    if not ok:
        raise RuntimeError("OpenCV could not encode the JPEG")
    data = buf.tobytes()
    decoded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    return data, decoded


def quantize(image: np.ndarray, bit_depth: int) -> np.ndarray:
    """Float full-scale image (clipped to ``[0, 1]``) to ``uint8`` (8) or ``uint16`` (16)."""
    if bit_depth not in (8, 16):
        raise ValueError(f"bit_depth must be 8 or 16, got {bit_depth!r}")
    top = (1 << bit_depth) - 1
    q = np.rint(np.clip(image, 0.0, 1.0) * top)
    return q.astype(np.uint8 if bit_depth == 8 else np.uint16)


def render_image(
    width: int,
    height: int,
    spots: Spots,
    *,
    background: ArrayLike = 0.0,
    noise: SensorNoise | None = None,
    bit_depth: int | None = 8,
    color: bool = False,
    rng: np.random.Generator | None = None,
    saturation: bool = True,
    bloom: float = 0.0,
    bloom_length_px: float = 3.0,
    hot_pixels: HotPixels | None = None,
    column_bloom: float = 0.0,
    column_bloom_up: float = 0.5,
    gamma: float = 1.0,
    jpeg_quality: int | None = None,
) -> np.ndarray:
    """Render spots into a camera image (the module docstring lists the model).

    Args:
        width, height: image size in pixels.
        spots: :class:`Spots` (LEDs and distractors alike).
        background: ambient signal, see :func:`render_signal`.
        noise: :class:`SensorNoise`, or ``None`` for a noise-free image
            (the black level is then 0 too).
        bit_depth: 8, 16, or ``None`` for the float64 image in full-scale
            units (clipped to ``[0, 1]`` when ``saturation``).
        color: BGR ``(H, W, 3)`` instead of grey ``(H, W)``.
        rng: the generator for the noise; required when ``noise`` is given.
        saturation: clip at the full well (``False`` keeps values above 1
            in a float image; integer images always clip).
        bloom: fraction (0..1) of the charge above full well spilt along
            the column; ``bloom_length_px`` its decay length.
        hot_pixels: a fixed pattern of hot pixels.
        column_bloom: fraction (0..1) of the charge above full well that
            fills the column's neighbouring pixels up to full well (a CCD's
            blooming streak; :func:`_column_bloom`), the rest drained.
        column_bloom_up: the part of it flowing towards the top (0.5:
            symmetric).
        gamma: the camera's tone curve: the clipped linear signal ``x`` is
            written as ``x ** (1 / gamma)`` (2.2 for a webcam's sRGB-like
            output; 1: linear).
        jpeg_quality: compress the 8-bit image as a JPEG of this quality
            (4:2:0 chroma for colour) and return what a decoder gets back
            (:func:`compress_jpeg`); ``None``: no compression.

    Returns:
        ``(H, W)`` or ``(H, W, 3)`` ``uint8`` / ``uint16`` / ``float64``.
    """
    if bit_depth not in (8, 16, None):
        raise ValueError(f"bit_depth must be 8, 16 or None, got {bit_depth!r}")
    if not (0.0 <= bloom <= 1.0):
        raise ValueError(f"bloom must be in [0, 1], got {bloom}")
    if bloom and not bloom_length_px > 0:
        raise ValueError(f"bloom_length_px must be > 0, got {bloom_length_px}")
    if noise is not None and rng is None:
        raise ValueError("render_image: pass rng (a numpy Generator) when noise is on, for determinism")
    if not (0.0 <= column_bloom <= 1.0 and 0.0 <= column_bloom_up <= 1.0):
        raise ValueError(f"column_bloom and column_bloom_up must be in [0, 1], got {column_bloom}, {column_bloom_up}")
    if not (gamma > 0 and math.isfinite(gamma)):
        raise ValueError(f"gamma must be a positive number, got {gamma}")
    if jpeg_quality is not None and bit_depth != 8:
        raise ValueError("jpeg_quality needs bit_depth=8")
    sig = render_signal(width, height, spots, background=background, color=color, hot_pixels=hot_pixels)
    if bloom:
        sig = _bloom(sig, bloom, bloom_length_px)
    if column_bloom:
        sig = _column_bloom(sig, column_bloom, column_bloom_up)
    if noise is not None:
        fw = noise.full_well_e
        if fw and math.isfinite(fw):
            sig = rng.poisson(np.maximum(sig, 0.0) * fw).astype(np.float64) / fw
        if saturation:
            np.minimum(sig, 1.0, out=sig)
        if noise.read_noise:
            sig += rng.normal(0.0, noise.read_noise, size=sig.shape)
        sig += noise.black_level
    if gamma != 1.0:
        sig = np.clip(sig, 0.0, 1.0) ** (1.0 / gamma)
    if bit_depth is None:
        if saturation:
            np.clip(sig, 0.0, 1.0, out=sig)
        return sig
    img = quantize(sig, bit_depth)
    if jpeg_quality is not None:
        img = compress_jpeg(img, jpeg_quality)[1]
    return img


# ------------------------------------------------------------------ distractors
def random_distractors(
    rng: np.random.Generator,
    width: int,
    height: int,
    count: int,
    *,
    kinds: tuple[str, ...] = DISTRACTOR_KINDS,
    led_uv_px: ArrayLike | None = None,
    led_flux: ArrayLike | None = None,
    led_color_bgr: ArrayLike | None = None,
) -> Spots:
    """``count`` distractor blobs of randomly chosen kinds.

    Kinds:
        ``reflection``: a floor/wall reflection of an LED: below one of the
            ``led_uv_px`` (10-150 px lower, a few px sideways; anywhere if no
            LED is given), 3-20 % of that LED's flux (``led_flux``),
            elongated vertically (sigma 1.5-4 x 0.8-2 px), same colour.
        ``lamp``: a room light: large (sigma 8-40 px), peak 0.3-1.2 of full
            scale, warm white.
        ``blob``: a small random bright spot (sigma 0.7-2.5 px, peak
            0.1-0.8), as from a shiny object or another light.

    Returns:
        :class:`Spots` labelled with their kind.
    """
    count = int(count)
    if count < 0:
        raise ValueError(f"distractor count must be >= 0, got {count}")
    for k in kinds:
        if k not in DISTRACTOR_KINDS:
            raise ValueError(f"unknown distractor kind {k!r}; expected one of {DISTRACTOR_KINDS}")
    if count == 0 or not kinds:
        return Spots.empty()
    leds = None if led_uv_px is None else np.asarray(led_uv_px, dtype=np.float64).reshape(-1, 2)
    if leds is not None and len(leds) == 0:
        leds = None
    parts = []
    for _ in range(count):
        kind = kinds[int(rng.integers(len(kinds)))]
        if kind == "reflection":
            s = np.array([rng.uniform(1.5, 4.0), rng.uniform(0.8, 2.0)])
            if leds is not None:
                m = int(rng.integers(len(leds)))
                uv = leds[m] + np.array([rng.uniform(-4, 4), rng.uniform(10, 150)])
                base = float(np.asarray(led_flux).reshape(-1)[m]) if led_flux is not None else 2.0
                col = (
                    np.asarray(led_color_bgr, dtype=np.float64).reshape(-1, 3)[m]
                    if led_color_bgr is not None
                    else np.ones(3)
                )
            else:
                uv = np.array([rng.uniform(0, width - 1), rng.uniform(0, height - 1)])
                base, col = 2.0 * np.pi * 1.5**2, np.ones(3)
            flux = base * rng.uniform(0.03, 0.2)
            ang = np.pi / 2 + rng.uniform(-0.15, 0.15)
        elif kind == "lamp":
            sd = rng.uniform(8.0, 40.0)
            s = np.array([sd * rng.uniform(1.0, 1.5), sd])
            uv = np.array([rng.uniform(0, width - 1), rng.uniform(0, height - 1)])
            flux = rng.uniform(0.3, 1.2) * 2 * np.pi * s[0] * s[1]
            ang = rng.uniform(0, np.pi)
            col = np.array([0.75, 0.9, 1.0])
        else:
            sd = rng.uniform(0.7, 2.5)
            s = np.array([sd * rng.uniform(1.0, 1.6), sd])
            uv = np.array([rng.uniform(0, width - 1), rng.uniform(0, height - 1)])
            flux = rng.uniform(0.1, 0.8) * 2 * np.pi * s[0] * s[1]
            ang = rng.uniform(0, np.pi)
            col = rng.uniform(0.5, 1.0, size=3)
            col /= col.max()
        parts.append(Spots.make(uv, s[None, :], flux=flux, angle=ang, color_bgr=col, label=(kind,)))
    return Spots.concat(*parts)
