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
   spills along the column, decaying as ``exp(-|dv| / bloom_length_px)``.
3. *Shot noise*: ``E * full_well_e`` electrons, Poisson.
4. *Saturation*: electrons clip at the full well.
5. *Read noise*: Gaussian, ``read_noise`` full-scale units (std), then the
   black level is added and the ADC clips to ``[0, 1]``.
6. *Quantisation* to ``bit_depth`` bits (``round(x * (2**bits - 1))``),
   ``uint8`` or ``uint16``; ``bit_depth=None`` returns the float image.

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

Everything is deterministic given the ``rng`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import convolve1d
from scipy.special import erf

__all__ = [
    "Spots",
    "SensorNoise",
    "HotPixels",
    "render_signal",
    "render_image",
    "random_distractors",
    "quantize",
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

    Build with :meth:`make` (broadcasts scalars, accepts ``peak`` instead of
    ``flux``) and join with :meth:`concat`.
    """

    uv_px: np.ndarray
    sigma_px: np.ndarray
    flux: np.ndarray
    angle: np.ndarray
    color_bgr: np.ndarray
    label: tuple = field(default=())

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
        for name, a in (("uv_px", uv), ("sigma_px", sig), ("flux", flux), ("angle", angle), ("color_bgr", col)):
            a = np.array(a)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "label", label)

    def __len__(self) -> int:
        return self.uv_px.shape[0]

    @property
    def peak(self) -> np.ndarray:
        """``(N,)`` peak of the continuous profile, full-scale units."""
        return self.flux / (2 * np.pi * self.sigma_px[:, 0] * self.sigma_px[:, 1])

    @classmethod
    def make(
        cls, uv_px, sigma_px=1.0, *, flux=None, peak=None, angle=0.0, color_bgr=(1.0, 1.0, 1.0), label=()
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
        """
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
        )

    @classmethod
    def empty(cls) -> Spots:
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
    width: int, height: int, spots: Spots, *, background=0.0, color: bool = False, hot_pixels: HotPixels | None = None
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
    for k in range(len(spots)):
        u, v = spots.uv_px[k]
        s1, s2 = spots.sigma_px[k]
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
    background=0.0,
    noise: SensorNoise | None = None,
    bit_depth: int | None = 8,
    color: bool = False,
    rng: np.random.Generator | None = None,
    saturation: bool = True,
    bloom: float = 0.0,
    bloom_length_px: float = 3.0,
    hot_pixels: HotPixels | None = None,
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
    sig = render_signal(width, height, spots, background=background, color=color, hot_pixels=hot_pixels)
    if bloom:
        sig = _bloom(sig, bloom, bloom_length_px)
    if noise is not None:
        fw = noise.full_well_e
        if fw and math.isfinite(fw):
            sig = rng.poisson(np.maximum(sig, 0.0) * fw).astype(np.float64) / fw
        if saturation:
            np.minimum(sig, 1.0, out=sig)
        if noise.read_noise:
            sig += rng.normal(0.0, noise.read_noise, size=sig.shape)
        sig += noise.black_level
    if bit_depth is None:
        if saturation:
            np.clip(sig, 0.0, 1.0, out=sig)
        return sig
    return quantize(sig, bit_depth)


# ------------------------------------------------------------------ distractors
def random_distractors(
    rng: np.random.Generator,
    width: int,
    height: int,
    count: int,
    *,
    kinds: tuple[str, ...] = DISTRACTOR_KINDS,
    led_uv_px=None,
    led_flux=None,
    led_color_bgr=None,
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
