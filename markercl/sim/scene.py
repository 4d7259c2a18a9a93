"""Simulated scene: options, cameras, rigs, trajectories, LED projections.

Pure numpy (plus :class:`markercl.camera.Camera` for the exact distorted
projection). No file is read or written here; :mod:`markercl.sim.dataset`
writes the dataset.

Defaults follow Section 4 of Dugas, Giguere & Rekleitis: Logitech C905
cameras with a 75 degree diagonal field of view, white LEDs with a 140
degree viewing angle, LED baselines ``d_A = 0.831 m`` and ``d_B = 0.757 m``
with the camera midway and its optical axis perpendicular to the rod, rig A
static on a table, rig B on a tripod 3.5-6.5 m away at 1-2 m height,
"oriented in arbitrary directions" while both rigs see each other.

World frame ``W`` is the motion-capture world: ``y`` up, floor at
``y = 0``. Each rig's frame is its camera's OpenCV frame
(``docs/conventions.md``).

Parametrisation of a rig-B pose (per frame), relative to rig A:

``distance``  camera-to-camera distance, metres;
``azimuth``   horizontal angle of B seen from A, from A's forward direction
              towards A's right (radians);
``height``    height of B's camera above the floor (metres);
``yaw, pitch, roll``  B's rotation away from looking straight at A, upright:
              ``R_wb = R_look(B -> A) Rz(roll) Rx(pitch) Ry(yaw)``, so
              ``yaw``/``pitch`` move A's image off B's image centre and
              ``roll`` turns B about its line of sight to A.

Rig A's pose in the world is ``(x, height, z, yaw, pitch, roll)``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from markercl.camera import Camera
from markercl.errors import MarkerclError
from markercl.geometry import compose_poses, invert_pose, normalize, transform_points
from markercl.rig import Rig

if TYPE_CHECKING:
    from typing import Any

    from numpy.typing import ArrayLike

__all__ = [
    "SimOptionError",
    "SimConfig",
    "Scene",
    "Trajectory",
    "LedView",
    "parse_range",
    "parse_color",
    "parse_resolution",
    "parse_floats",
    "rig_markers",
    "make_camera",
    "build_scene",
    "project_leds",
    "led_relative_intensity",
    "look_rotation",
    "COLORS_BGR",
    "MOTIONS",
]

MOTIONS = ("static", "smooth")
UP_W = np.array([0.0, 1.0, 0.0])  # mocap world: y up

# Relative BGR response of the camera to each LED colour (after white balance;
# a little crosstalk between the Bayer channels).
COLORS_BGR = {
    "white": (1.0, 1.0, 1.0),
    "red": (0.04, 0.12, 1.0),
    "green": (0.15, 1.0, 0.12),
    "blue": (1.0, 0.3, 0.03),
    "yellow": (0.08, 0.9, 1.0),
    "cyan": (1.0, 0.95, 0.1),
    "magenta": (1.0, 0.1, 0.9),
}
_DISTINCT = ("red", "green", "red", "green")  # A.L, A.R, B.L, B.R


class SimOptionError(MarkerclError, ValueError):
    """An invalid simulation option. ``option`` names the :class:`SimConfig` field."""

    def __init__(self, option: str, problem: str):
        self.option = option
        self.problem = problem
        super().__init__(f"{option}: {problem}")


# ------------------------------------------------------------------ parsing
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_RANGE = re.compile(rf"^\s*({_NUM})\s*(?:,|:|\.\.|-)\s*({_NUM})\s*$")


def parse_range(text: object, option: str = "range", *, integer: bool = False) -> tuple[float, float]:
    """``"3.5-6.5"``, ``"3.5,6.5"``, ``"-20:20"``, ``"-20,20"`` or ``"4"`` -> ``(lo, hi)``.

    A pair given as a tuple or list is accepted too. Raises
    :class:`SimOptionError` naming ``option`` for anything else or ``lo > hi``.
    """
    if isinstance(text, (tuple, list)):
        if len(text) != 2:
            raise SimOptionError(option, f"expected MIN,MAX, got {text!r}")
        lo, hi = text
    elif isinstance(text, (int, float)) and not isinstance(text, bool):
        lo = hi = text
    else:
        s = str(text).strip()
        m = _RANGE.match(s)
        if m:
            lo, hi = m.group(1), m.group(2)
        elif re.fullmatch(_NUM, s):
            lo = hi = s
        else:
            raise SimOptionError(option, f"expected a number or a range MIN,MAX (e.g. 1-3 or -20,20), got {text!r}")
    try:
        lo, hi = float(lo), float(hi)
    except (TypeError, ValueError):
        raise SimOptionError(option, f"expected numbers, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise SimOptionError(option, f"expected finite numbers, got {text!r}")
    if lo > hi:
        raise SimOptionError(option, f"minimum {lo:g} is larger than maximum {hi:g}")
    if integer:
        if lo != int(lo) or hi != int(hi):
            raise SimOptionError(option, f"expected whole numbers, got {text!r}")
        return (int(lo), int(hi))
    return (lo, hi)


def parse_resolution(text: object, option: str = "width") -> tuple[int, int]:
    """``"1600x1200"`` -> ``(1600, 1200)``."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX*,]\s*(\d+)\s*", str(text))
    if not m:
        raise SimOptionError(option, f"expected WIDTHxHEIGHT in pixels (e.g. 1600x1200), got {text!r}")
    return int(m.group(1)), int(m.group(2))


def parse_floats(text: object, option: str) -> tuple[float, ...]:
    """``"-0.08,0.02,0,0,0"`` -> floats; ``"none"`` or ``""`` -> ``()``."""
    s = str(text).strip().lower()
    if s in ("", "none", "0"):
        return ()
    try:
        vals = tuple(float(x) for x in s.replace(" ", ",").split(",") if x)
    except ValueError:
        raise SimOptionError(option, f"expected comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise SimOptionError(option, f"expected finite numbers, got {text!r}")
    return vals


def parse_color(text: object, option: str = "led_colors") -> tuple[float, float, float]:
    """A colour name (``COLORS_BGR``) or ``B/G/R`` triple in [0, 1] -> BGR, maximum 1."""
    s = str(text).strip().lower()
    if s in COLORS_BGR:
        return COLORS_BGR[s]
    parts = s.split("/")
    try:
        bgr = tuple(float(p) for p in parts)
    except ValueError:
        bgr = ()
    if len(bgr) != 3 or min(bgr) < 0 or max(bgr) <= 0 or not all(math.isfinite(c) for c in bgr):
        raise SimOptionError(
            option, f"unknown colour {text!r}: use one of {', '.join(COLORS_BGR)} or B/G/R with values in [0, 1]"
        )
    m = max(bgr)
    return tuple(c / m for c in bgr)


# ------------------------------------------------------------------ config
@dataclass(frozen=True)
class SimConfig:
    """Every option of a simulation (units: metres, degrees, seconds, pixels).

    Angles are in **degrees** here because they are user options; the code
    converts them once. Ranges are ``(min, max)`` tuples. ``None`` means
    "derived" (see the field comments). ``docs/simulator.md`` documents each
    field and the matching ``markercl simulate`` option.
    """

    frames: int = 30
    seed: int = 0
    # cameras
    width: int | None = None  # None: from --calib, else 1600
    height: int | None = None  # None: from --calib, else 1200
    fov_deg: float = 75.0  # diagonal field of view of the generated cameras
    distortion: tuple = (-0.08, 0.02, 0.0, 0.0, 0.0)  # radtan k1 k2 p1 p2 k3 (nominal)
    camera_spread: float = 1.0  # scale of the random per-camera differences (0: identical)
    calib_a: str | None = None  # calibration file for A's camera (overrides the above)
    calib_b: str | None = None
    calib_format: str = "opencv"  # format of the calibration files written
    # rigs
    baseline_a: float = 0.831
    baseline_b: float = 0.757
    offset_a: float = 0.0  # camera offset from the L-R line, metres
    offset_a_dir: float = 0.0  # direction in the rig's y-z plane: 0 above, 90 in front, 180 below
    offset_b: float = 0.0
    offset_b_dir: float = 0.0
    # geometry of the poses
    distance: tuple = (3.5, 6.5)  # camera-to-camera, paper Section 4
    height_b: tuple = (1.0, 2.0)  # B's camera above the floor, paper Section 4
    height_a: tuple = (0.9, 1.2)  # A on a table
    yaw: tuple = (-20.0, 20.0)  # B's look-off from A, about B's y
    pitch: tuple = (-12.0, 12.0)  # about B's x
    roll: tuple = (-20.0, 20.0)  # about B's line of sight to A
    margin_px: float = 20.0  # LED projections at least this far inside the images
    motion: str = "static"  # static (tripod poses, as in the paper) or smooth
    fps: float | None = None  # camera frame rate; None: 1 Hz static, 15 Hz smooth
    motion_period: float = 2.0  # smooth: seconds between random control poses
    a_moving: bool = False  # rig A moves too (smoothly, small motions)
    speed: float | None = None  # smooth: mean speed of B relative to A, m/s (sets the period); None: period
    camera_offset_ms: float = 0.0  # rig B's images this long after rig A's (unsynchronised cameras)
    occlude: float = 0.0  # fraction of the images with one LED hidden (occluded)
    # LEDs and image formation
    led_brightness: float = 0.7  # peak (fraction of full scale) on axis at 5 m
    led_blur_px: float = 1.0  # Gaussian blur sigma (defocus, optics), pixels
    led_size: float = 0.003  # emitter diameter, metres
    led_viewing_angle: float = 140.0  # full angle at half intensity (paper: 140)
    led_colors: tuple = ("white", "white", "white", "white")  # A.L A.R B.L B.R
    color: bool | None = None  # BGR images; None: iff an LED is not white
    bit_depth: int = 8
    image_format: str = "png"  # png, or pnm (.pgm grey / .ppm colour)
    background: float = 0.01  # ambient signal, fraction of full scale
    read_noise: float = 1.5  # std, in 8-bit grey levels
    full_well: float = 4000.0  # electrons (shot noise); 0 disables shot noise
    black_level: float = 2.0  # 8-bit grey levels
    hot_pixels: int = 0  # per camera, fixed pattern
    bloom: float = 0.0  # fraction of charge above full well spilt along columns
    # real LEDs (docs/simulator.md "LEDs as real cameras show them")
    led_profile: str = "gaussian"  # gaussian (blur and emitter size as one Gaussian) or disc (a diffuser's disc)
    led_halo: float = 0.0  # fraction of each LED's light in a faint wide halo (glare)
    led_halo_px: tuple = (6.0, 6.0)  # halo core radius range, px (Moffat profile)
    led_halo_beta: float = 2.0  # halo power: (1 + r^2/r0^2)^-beta
    defocus_px: float = 0.0  # radius of a defocus disc the LEDs are blurred with, px
    motion_blur_px: tuple = (0.0, 0.0)  # length range of a motion streak per image, px (random direction)
    column_bloom: float = 0.0  # fraction of the charge above full well filling its column up to full well
    column_bloom_up: float = 0.5  # the part of it flowing towards the top
    gamma: float = 1.0  # tone curve: signal ** (1 / gamma) (2.2: a webcam's sRGB-like output)
    jpeg_quality: int | None = None  # write JPEG images of this quality (4:2:0 chroma for colour)
    distractors: tuple = (0, 0)  # per image, (min, max)
    distractor_kinds: tuple = ("reflection", "lamp", "blob")
    drop_prob: float = 0.0  # probability that an LED is missing from an image
    # motion capture
    mocap: bool = True
    mocap_rate: float = 120.0
    mocap_noise: float = 0.0002  # position noise std, metres
    mocap_noise_deg: float = 0.05  # orientation noise std, degrees
    mocap_dropout: float = 0.002  # probability per sample that a tracking gap starts
    mocap_time_offset: float = 0.0  # t_mocap = t_camera + offset, seconds (markercl evaluate --time-offset)
    mocap_version: str = "1.23"
    mocap_units: str = "Meters"

    def __post_init__(self):
        self.validate()

    # -------------------------------------------------------------- checks
    def validate(self) -> None:
        """Raise :class:`SimOptionError` naming the first bad field."""

        def num(name, lo=None, hi=None, lo_open=False, allow_none=False):
            v = getattr(self, name)
            if v is None and allow_none:
                return
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SimOptionError(name, f"expected a finite number, got {v!r}")
            if lo is not None and (v <= lo if lo_open else v < lo):
                raise SimOptionError(name, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
            if hi is not None and v > hi:
                raise SimOptionError(name, f"must be <= {hi:g}, got {v:g}")

        def rng_(name, lo=None, hi=None, lo_open=False):
            v = getattr(self, name)
            a, b = parse_range(v, name)
            if lo is not None and (a <= lo if lo_open else a < lo):
                raise SimOptionError(name, f"values must be {'>' if lo_open else '>='} {lo:g}, got {a:g}")
            if hi is not None and b > hi:
                raise SimOptionError(name, f"values must be <= {hi:g}, got {b:g}")
            object.__setattr__(self, name, (a, b))

        if isinstance(self.frames, bool) or not isinstance(self.frames, int) or self.frames < 1:
            raise SimOptionError("frames", f"expected a whole number >= 1, got {self.frames!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SimOptionError("seed", f"expected a whole number >= 0, got {self.seed!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= 20000):
                raise SimOptionError(name, f"expected a whole number of pixels in [16, 20000], got {v!r}")
        num("fov_deg", 1.0, 170.0)
        d = tuple(self.distortion)
        if len(d) not in (0, 4, 5, 8) or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in d):
            raise SimOptionError("distortion", f"expected 4, 5 or 8 radtan coefficients (or none), got {d!r}")
        object.__setattr__(self, "distortion", tuple(float(x) for x in d))
        num("camera_spread", 0.0, 10.0)
        for name in ("calib_a", "calib_b"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, (str, Path)):
                raise SimOptionError(name, f"expected a path, got {v!r}")
            if v is not None:
                object.__setattr__(self, name, str(v))
        if self.calib_format not in ("opencv", "ros", "kalibr"):
            raise SimOptionError("calib_format", f"expected opencv, ros or kalibr, got {self.calib_format!r}")
        num("baseline_a", 0.0, 100.0, lo_open=True)
        num("baseline_b", 0.0, 100.0, lo_open=True)
        num("offset_a", 0.0, 100.0)
        num("offset_b", 0.0, 100.0)
        num("offset_a_dir")
        num("offset_b_dir")
        rng_("distance", 0.0, lo_open=True)
        rng_("height_b", 0.0, 100.0)
        rng_("height_a", 0.0, 100.0)
        rng_("yaw", -80.0, 80.0)
        rng_("pitch", -80.0, 80.0)
        rng_("roll", -180.0, 180.0)
        num("margin_px", 0.0)
        if self.motion not in MOTIONS:
            raise SimOptionError("motion", f"expected one of {', '.join(MOTIONS)}, got {self.motion!r}")
        num("fps", 0.0, 10000.0, lo_open=True, allow_none=True)
        num("motion_period", 0.0, lo_open=True)
        if not isinstance(self.a_moving, bool):
            raise SimOptionError("a_moving", f"expected true or false, got {self.a_moving!r}")
        num("speed", 0.0, 100.0, lo_open=True, allow_none=True)
        if self.speed is not None and self.motion != "smooth":
            raise SimOptionError("speed", "needs the smooth motion (--motion smooth)")
        num("camera_offset_ms", -1000.0, 1000.0)
        num("occlude", 0.0, 1.0)
        num("led_brightness", 0.0)
        num("led_blur_px", 0.0, 1000.0, lo_open=True)
        num("led_size", 0.0, 1.0)
        num("led_viewing_angle", 0.0, 180.0, lo_open=True)
        cols = self.led_colors
        if isinstance(cols, str):
            cols = (cols,)
        cols = tuple(cols)
        if cols in (("distinct",), ("lr",)):
            cols = _DISTINCT
        if len(cols) == 1:
            cols = cols * 4
        if len(cols) == 2:
            cols = cols * 2
        if len(cols) != 4:
            raise SimOptionError(
                "led_colors", f"expected 1, 2 (L, R) or 4 (A.L, A.R, B.L, B.R) colours, got {len(cols)}"
            )
        for c in cols:
            parse_color(c)
        object.__setattr__(self, "led_colors", tuple(str(c).lower() for c in cols))
        if self.color is not None and not isinstance(self.color, bool):
            raise SimOptionError("color", f"expected true, false or none, got {self.color!r}")
        if self.bit_depth not in (8, 16) or isinstance(self.bit_depth, bool):
            raise SimOptionError("bit_depth", f"expected 8 or 16, got {self.bit_depth!r}")
        if self.image_format not in ("png", "pnm", "jpg"):
            raise SimOptionError("image_format", f"expected png, pnm or jpg, got {self.image_format!r}")
        if self.jpeg_quality is not None:
            q = self.jpeg_quality
            if isinstance(q, bool) or not isinstance(q, int) or not 1 <= q <= 100:
                raise SimOptionError("jpeg_quality", f"expected a whole number 1-100, got {q!r}")
            if self.image_format == "pnm":
                raise SimOptionError("jpeg_quality", "JPEG images cannot be written as pnm")
            object.__setattr__(self, "image_format", "jpg")
        elif self.image_format == "jpg":
            object.__setattr__(self, "jpeg_quality", 90)
        if self.image_format == "jpg" and self.bit_depth != 8:
            raise SimOptionError("jpeg_quality", f"JPEG images are 8 bit, got bit_depth {self.bit_depth}")
        num("background", 0.0, 1.0)
        num("read_noise", 0.0, 255.0)
        num("full_well", 0.0, 1e9)
        num("black_level", 0.0, 254.0)
        if isinstance(self.hot_pixels, bool) or not isinstance(self.hot_pixels, int) or self.hot_pixels < 0:
            raise SimOptionError("hot_pixels", f"expected a whole number >= 0, got {self.hot_pixels!r}")
        num("bloom", 0.0, 1.0)
        if self.led_profile not in ("gaussian", "disc"):
            raise SimOptionError("led_profile", f"expected gaussian or disc, got {self.led_profile!r}")
        num("led_halo", 0.0, 1.0)
        rng_("led_halo_px", 0.0, 1000.0, lo_open=True)
        num("led_halo_beta", 1.0, 10.0, lo_open=True)
        num("defocus_px", 0.0, 1000.0)
        rng_("motion_blur_px", 0.0, 10000.0)
        num("column_bloom", 0.0, 1.0)
        num("column_bloom_up", 0.0, 1.0)
        num("gamma", 0.1, 10.0)
        lo, hi = parse_range(self.distractors, "distractors", integer=True)
        if lo < 0 or hi > 1000:
            raise SimOptionError("distractors", f"expected counts in [0, 1000], got {lo}-{hi}")
        object.__setattr__(self, "distractors", (lo, hi))
        kinds = self.distractor_kinds
        kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
        from markercl.sim.render import DISTRACTOR_KINDS

        for k in kinds:
            if k not in DISTRACTOR_KINDS:
                raise SimOptionError(
                    "distractor_kinds", f"unknown kind {k!r}; expected some of {', '.join(DISTRACTOR_KINDS)}"
                )
        if not kinds and hi > 0:
            raise SimOptionError("distractor_kinds", "no kinds given but distractors requested")
        object.__setattr__(self, "distractor_kinds", kinds)
        num("drop_prob", 0.0, 1.0)
        if not isinstance(self.mocap, bool):
            raise SimOptionError("mocap", f"expected true or false, got {self.mocap!r}")
        num("mocap_rate", 0.0, 100000.0, lo_open=True)
        num("mocap_noise", 0.0, 1.0)
        num("mocap_noise_deg", 0.0, 90.0)
        num("mocap_dropout", 0.0, 0.5)
        num("mocap_time_offset", -1e9, 1e9)
        if self.mocap_version not in ("1.21", "1.23"):
            raise SimOptionError("mocap_version", f"expected 1.21 or 1.23, got {self.mocap_version!r}")
        if self.mocap_units not in ("Meters", "Centimeters", "Millimeters"):
            raise SimOptionError(
                "mocap_units", f"expected Meters, Centimeters or Millimeters, got {self.mocap_units!r}"
            )

    # -------------------------------------------------------------- derived
    @property
    def frame_rate(self) -> float:
        """Camera frames per second: ``fps``, else 1 for a static scene and 15 for a moving one."""
        if self.fps is not None:
            return float(self.fps)
        return 1.0 if self.motion == "static" else 15.0

    @property
    def camera_offset(self) -> float:
        """Rig B's image time minus rig A's, seconds."""
        return self.camera_offset_ms / 1000.0

    @property
    def is_color(self) -> bool:
        """True for colour images: ``color`` when given, else whether any LED is not white."""
        if self.color is not None:
            return self.color
        return any(c != "white" for c in self.led_colors)

    def led_bgr(self) -> np.ndarray:
        """``(2, 2, 3)``: ``[rig A/B, L/R]`` BGR responses."""
        return np.array([parse_color(c) for c in self.led_colors], dtype=np.float64).reshape(2, 2, 3)

    def to_dict(self) -> dict:
        """Plain (YAML-safe) values, for the ``simulation:`` block of ``dataset.yaml``."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def replace(self, **changes: Any) -> SimConfig:
        """A copy with ``changes`` applied (:func:`dataclasses.replace`)."""
        return replace(self, **changes)


# ------------------------------------------------------------------ rotations
def _rot(axis: int, angle) -> np.ndarray:
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def look_rotation(forward_w: ArrayLike, up_w: ArrayLike = UP_W) -> np.ndarray:
    """Camera-to-world rotations ``R_wc`` of upright cameras looking along ``forward_w``.

    Columns are the camera's x (right), y (down) and z (forward) axes in the
    world; ``x = forward x up`` normalised, ``y = z x x``. Shapes
    ``(..., 3) -> (..., 3, 3)``.
    """
    z = normalize(forward_w)
    x = normalize(np.cross(z, np.broadcast_to(up_w, z.shape)))
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


# ------------------------------------------------------------------ rigs and cameras
def rig_markers(baseline: float, offset: float = 0.0, offset_dir_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """LED positions ``L, R`` (rig camera frame) of a rod along the camera's x axis.

    The camera sits midway along the rod (``d_L = d_R = d / 2``, as in the
    paper's rigs); ``offset`` moves it off the rod: ``S = C - F`` has length
    ``offset`` in the camera's y-z plane, direction ``offset_dir_deg`` from
    "camera above the rod" (``-y``) towards "camera in front of it" (``+z``).
    """
    phi = math.radians(offset_dir_deg)
    S = offset * np.array([0.0, -math.cos(phi), math.sin(phi)])
    F = -S
    L = F + np.array([-baseline / 2, 0.0, 0.0])
    R = F + np.array([baseline / 2, 0.0, 0.0])
    return L, R


def _focal_for_fov(width: int, height: int, fov_rad: float, dist, cx: float, cy: float, aspect: float) -> float:
    """Focal length (px) giving the diagonal field of view ``fov_rad`` with this distortion."""

    def fov(f):
        cam = Camera(K=[[f, 0, cx], [0, f * aspect, cy], [0, 0, 1]], dist=dist, width=width, height=height)
        return cam.diagonal_fov()

    half_diag = 0.5 * math.hypot(width, height)
    f = half_diag / math.tan(fov_rad / 2)  # pinhole start
    for _ in range(60):
        g = fov(f)
        if not math.isfinite(g):
            raise SimOptionError("distortion", "the distortion folds back inside the image at this field of view")
        err = g - fov_rad
        if abs(err) < 1e-12:
            break
        h = f * 1e-6
        dg = (fov(f + h) - g) / h
        f = f - err / dg
        if not (f > 0 and math.isfinite(f)):
            raise SimOptionError("fov_deg", "cannot reach this field of view with this distortion")
    return f


def make_camera(cfg: SimConfig, which: str, rng: np.random.Generator) -> Camera:
    """A generated C905-like camera (``which`` = ``"A"`` or ``"B"``).

    Nominal: ``cfg.width x cfg.height``, principal point near the centre,
    square pixels, ``cfg.distortion``, focal length solved so the diagonal
    field of view (with distortion) is ``cfg.fov_deg``. Each camera differs
    from the nominal one by a seeded random amount times
    ``cfg.camera_spread`` (principal point ~0.4 % of the width, aspect
    ~0.2 %, field of view ~0.4 deg, k1 ~0.01), as two units of one model do.
    """
    w = cfg.width or 1600
    h = cfg.height or 1200
    s = cfg.camera_spread
    dpp = rng.normal(0.0, 0.004 * w, size=2) * s
    aspect = 1.0 + rng.normal(0.0, 0.002) * s
    dfov = rng.normal(0.0, 0.4) * s
    dist = np.array(cfg.distortion, dtype=np.float64)
    if dist.size:
        dist[0] += rng.normal(0.0, 0.01) * s
    cx, cy = (w - 1) / 2 + dpp[0], (h - 1) / 2 + dpp[1]
    f = _focal_for_fov(w, h, math.radians(cfg.fov_deg + dfov), dist, cx, cy, aspect)
    return Camera(K=[[f, 0, cx], [0, f * aspect, cy], [0, 0, 1]], dist=dist, width=w, height=h, name=which)


# ------------------------------------------------------------------ trajectories
def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _bspline(ctrl: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Uniform cubic B-spline through (near) control points ``ctrl (M, D)`` at parameters ``s`` in [0, M-1].

    The ends are clamped by repeating the first and last control point, so
    the curve stays in the convex hull of the control points.
    """
    M = ctrl.shape[0]
    P = np.concatenate([ctrl[:1], ctrl[:1], ctrl, ctrl[-1:], ctrl[-1:]], axis=0)
    s = np.clip(s, 0.0, M - 1)
    i = np.minimum(np.floor(s).astype(int), M - 2) if M > 1 else np.zeros(s.shape, dtype=int)
    u = (s - i)[:, None]
    b0 = (1 - u) ** 3 / 6
    b1 = (3 * u**3 - 6 * u**2 + 4) / 6
    b2 = (-3 * u**3 + 3 * u**2 + 3 * u + 1) / 6
    b3 = u**3 / 6
    # segment i uses P[i+1 .. i+4] (shifted by the two repeated starts)
    return b0 * P[i + 1] + b1 * P[i + 2] + b2 * P[i + 3] + b3 * P[i + 4]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Rig poses as smooth functions of camera time.

    ``kind`` = ``static`` (keyframe poses held around each frame time, smooth
    moves in between, like the paper's tripod) or ``smooth`` (a cubic
    B-spline through random control poses every ``period`` seconds).

    Attributes:
        kind, t0: first frame's camera time, dt: frame interval, period.
        a_params: ``(K, 6)`` rig A world parameters ``x, h, z, yaw, pitch, roll``
            at the keyframes/control points (radians, metres).
        b_params: ``(K, 6)`` rig B parameters ``distance, azimuth, height, yaw, pitch, roll``.
        hold: static model: fraction of the frame interval the pose is held.
    """

    kind: str
    t0: float
    dt: float
    period: float
    a_params: np.ndarray
    b_params: np.ndarray
    hold: float = 0.6

    def _knots(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if self.kind == "static":
            x = (t - self.t0) / self.dt
            k = np.floor(x + 0.5)  # nearest keyframe
            frac = x - k  # in [-0.5, 0.5)
            h = self.hold / 2
            # moving towards k+1 after the hold, towards k-1 before it: blend on [h, 1-h] between k and k+1
            lo = np.where(frac >= 0, k, k - 1)
            pos = np.where(frac >= 0, frac, frac + 1)  # position in [0, 1) from lo
            w = _smoothstep((pos - h) / max(1 - 2 * h, 1e-12))
            return np.stack([lo, w], axis=1)
        return ((t - self.t0) / self.period)[:, None]

    def params_at(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(N, 6)`` parameters of A and of B at camera times ``t (N,)``."""
        kn = self._knots(t)
        if self.kind == "static":
            K = self.b_params.shape[0]
            lo = np.clip(kn[:, 0], 0, K - 1).astype(int)
            hi = np.clip(kn[:, 0] + 1, 0, K - 1).astype(int)
            w = kn[:, 1:2]
            pa = (1 - w) * self.a_params[lo] + w * self.a_params[hi]
            pb = (1 - w) * self.b_params[lo] + w * self.b_params[hi]
            return pa, pb
        s = kn[:, 0]
        return _bspline(self.a_params, s), _bspline(self.b_params, s)

    def poses_at(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World poses at camera times ``t (N,)``: ``R_wa, t_wa, R_wb, t_wb`` ``(N,3,3), (N,3)``."""
        pa, pb = self.params_at(t)
        return poses_from_params(pa, pb)

    def relative_at(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(R_ab, t_ab)`` at camera times ``t (N,)``."""
        R_wa, t_wa, R_wb, t_wb = self.poses_at(t)
        R_aw, t_aw = invert_pose(R_wa, t_wa)
        return compose_poses(R_aw, t_aw, R_wb, t_wb)


def poses_from_params(pa: np.ndarray, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World poses of both rigs from the parameters (module docstring). Batched ``(N, 6)``."""
    pa = np.atleast_2d(pa)
    pb = np.atleast_2d(pb)
    xa, ha, za, yaw_a, pitch_a, roll_a = pa.T
    fwd = np.stack([np.sin(yaw_a) * np.cos(pitch_a), np.sin(pitch_a), np.cos(yaw_a) * np.cos(pitch_a)], axis=-1)
    R_wa = look_rotation(fwd) @ _rot(2, roll_a)
    t_wa = np.stack([xa, ha, za], axis=-1)
    D, az, hb, yaw_b, pitch_b, roll_b = pb.T
    f_h = np.stack([np.sin(yaw_a), np.zeros_like(yaw_a), np.cos(yaw_a)], axis=-1)
    r_h = normalize(np.cross(f_h, np.broadcast_to(UP_W, f_h.shape)))
    dir_h = np.cos(az)[:, None] * f_h + np.sin(az)[:, None] * r_h
    sin_el = np.clip((hb - ha) / D, -1.0, 1.0)
    cos_el = np.sqrt(1 - sin_el**2)
    t_wb = t_wa + D[:, None] * (cos_el[:, None] * dir_h + sin_el[:, None] * UP_W)
    R_wl = look_rotation(t_wa - t_wb)
    R_wb = R_wl @ _rot(2, roll_b) @ _rot(0, pitch_b) @ _rot(1, yaw_b)
    return R_wa, t_wa, R_wb, t_wb


# ------------------------------------------------------------------ scene
@dataclass(frozen=True, eq=False)
class Scene:
    """Everything fixed in a simulation: the rigs (with their cameras) and the trajectory."""

    config: SimConfig
    rig_a: Rig
    rig_b: Rig
    trajectory: Trajectory
    frame_times: np.ndarray  # (N,) camera clock, seconds: rig A's image times
    frame_names: tuple

    @property
    def cameras(self) -> tuple[Camera, Camera]:
        """The two rigs' cameras ``(A, B)``."""
        return self.rig_a.camera, self.rig_b.camera

    @property
    def frame_times_b(self) -> np.ndarray:
        """``(N,)`` rig B's image times: A's plus ``config.camera_offset_ms``."""
        return self.frame_times + self.config.camera_offset


@dataclass(frozen=True, eq=False)
class LedView:
    """The four LED projections of one frame (``[camera A/B, marker L/R]``).

    ``camera`` = the camera that takes the image, ``marker`` = the *other*
    rig's LED it sees.

    Attributes:
        uv_px: ``(2, 2, 2)`` exact distorted projections (NaN where none).
        reason: ``(2, 2)`` ``ok``, ``behind``, ``outside``, ``facing_away``
            (``dropped`` is decided when rendering).
        distance: ``(2, 2)`` metres from the LED to the observing camera.
        off_axis: ``(2, 2)`` angle (radians) between the LED's axis and the
            direction to the observing camera.
        depth: ``(2, 2)`` the LED's z in the observing camera's frame.
    """

    uv_px: np.ndarray
    reason: np.ndarray
    distance: np.ndarray
    off_axis: np.ndarray
    depth: np.ndarray

    @property
    def in_view(self) -> np.ndarray:
        """``(2, 2)`` ``[camera A/B, marker L/R]``: whether the LED projects into the image (``reason == "ok"``)."""
        return self.reason == "ok"


def project_leds(rig_a: Rig, rig_b: Rig, R_ab: np.ndarray, t_ab: np.ndarray, margin_px: float = 0.0) -> LedView:
    """Project B's LEDs into A's camera and A's LEDs into B's camera for one pose.

    Args:
        R_ab, t_ab: ``(3, 3)``, ``(3,)`` pose of B in A.
        margin_px: an LED counts as ``outside`` unless its projection is at
            least this far inside the image area ``[-0.5, size - 0.5]``.
    """
    R_ab = np.asarray(R_ab, dtype=np.float64)
    t_ab = np.asarray(t_ab, dtype=np.float64)
    R_ba, t_ba = invert_pose(R_ab, t_ab)
    uv = np.full((2, 2, 2), np.nan)
    reason = np.full((2, 2), "ok", dtype=object)
    dist = np.zeros((2, 2))
    ang = np.zeros((2, 2))
    depth = np.zeros((2, 2))
    # camera A sees B's LEDs; camera B sees A's LEDs
    for ci, (cam, other, R, t, R_other_axis) in enumerate(
        ((rig_a.camera, rig_b, R_ab, t_ab, R_ab), (rig_b.camera, rig_a, R_ba, t_ba, R_ba))
    ):
        X = transform_points(R, t, other.markers)  # (2, 3) in the observing camera
        depth[ci] = X[:, 2]
        dist[ci] = np.linalg.norm(X, axis=1)
        led_axis = R_other_axis[:, 2]  # the other rig's +z in the observing frame
        to_cam = -X / dist[ci][:, None]
        ang[ci] = np.arccos(np.clip(to_cam @ led_axis, -1.0, 1.0))
        p = cam.pixels_from_rays(X)
        uv[ci] = p
        w, h = cam.width, cam.height
        for m in range(2):
            if not X[m, 2] > 0 or not np.all(np.isfinite(p[m])):
                reason[ci, m] = "behind"
                uv[ci, m] = np.nan
            elif not (
                -0.5 + margin_px <= p[m, 0] <= w - 0.5 - margin_px
                and -0.5 + margin_px <= p[m, 1] <= h - 0.5 - margin_px
            ):
                reason[ci, m] = "outside"
            elif ang[ci, m] >= np.pi / 2:
                reason[ci, m] = "facing_away"
    return LedView(uv_px=uv, reason=reason, distance=dist, off_axis=ang, depth=depth)


def led_relative_intensity(off_axis: ArrayLike, viewing_angle_deg: float = 140.0) -> np.ndarray:
    """Relative radiant intensity ``cos(theta)^m``, half at half the viewing angle, 0 beyond 90 deg.

    ``m = ln(0.5) / ln(cos(viewing_angle / 2))``; for the paper's 140 degree
    LEDs ``m = 0.644`` (a little broader than Lambertian).
    """
    half = math.radians(viewing_angle_deg / 2)
    if half >= math.pi / 2:
        m = 0.0
    else:
        m = math.log(0.5) / math.log(math.cos(half))
    c = np.cos(np.asarray(off_axis, dtype=np.float64))
    return np.where(c > 0, np.abs(c) ** m, 0.0)


def _sample_a(cfg: SimConfig, rng: np.random.Generator) -> np.ndarray:
    """Rig A's base world parameters: near one wall of the room, looking in, upright."""
    x = rng.uniform(-1.0, 1.0)
    h = rng.uniform(*cfg.height_a)
    z = rng.uniform(-3.5, -2.5)
    yaw = math.radians(rng.uniform(-20.0, 20.0))
    mid_b = 0.5 * (cfg.height_b[0] + cfg.height_b[1])
    mid_d = 0.5 * (cfg.distance[0] + cfg.distance[1])
    pitch = math.atan2(mid_b - h, mid_d) + math.radians(rng.uniform(-2.0, 2.0))
    roll = math.radians(rng.uniform(-2.0, 2.0))
    return np.array([x, h, z, yaw, pitch, roll])


def _a_wobble(base: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A moving rig A: a control pose near the base pose (+-0.25 m, +-8 deg yaw, +-3 deg pitch/roll)."""
    d = np.array(
        [
            rng.uniform(-0.25, 0.25),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.25, 0.25),
            math.radians(rng.uniform(-8, 8)),
            math.radians(rng.uniform(-3, 3)),
            math.radians(rng.uniform(-3, 3)),
        ]
    )
    return base + d


def _horizontal_half_fov(cam: Camera) -> float:
    """Largest horizontal angle (radians) at the left/right edge midpoints of the image."""
    rays = cam.rays_from_pixels(np.array([[-0.5, cam.cy], [cam.width - 0.5, cam.cy]]))
    return float(np.nanmax(np.abs(np.arctan2(rays[:, 0], rays[:, 2]))))


def _sample_b(cfg: SimConfig, rng: np.random.Generator, half_h: float) -> np.ndarray:
    D = rng.uniform(*cfg.distance)
    az = rng.uniform(-half_h, half_h)
    hb = rng.uniform(*cfg.height_b)
    yaw = math.radians(rng.uniform(*cfg.yaw))
    pitch = math.radians(rng.uniform(*cfg.pitch))
    roll = math.radians(rng.uniform(*cfg.roll))
    return np.array([D, az, hb, yaw, pitch, roll])


_MAX_TRIES = 2000


def _valid(rig_a: Rig, rig_b: Rig, pa: np.ndarray, pb: np.ndarray, margin: float) -> bool:
    if abs(pb[2] - pa[1]) >= pb[0]:
        return False
    R_wa, t_wa, R_wb, t_wb = poses_from_params(pa, pb)
    R_aw, t_aw = invert_pose(R_wa[0], t_wa[0])
    R_ab, t_ab = compose_poses(R_aw, t_aw, R_wb[0], t_wb[0])
    v = project_leds(rig_a, rig_b, R_ab, t_ab, margin)
    return bool(np.all(v.in_view) and np.all(v.off_axis < math.radians(80)))


def _draw_valid(cfg, rig_a, rig_b, pa, rng, what: str) -> np.ndarray:
    half_h = _horizontal_half_fov(rig_a.camera)
    for _ in range(_MAX_TRIES):
        pb = _sample_b(cfg, rng, half_h)
        if _valid(rig_a, rig_b, pa, pb, cfg.margin_px):
            return pb
    raise SimOptionError(
        "distance",
        f"cannot place rig B ({what}) with all four LEDs inside both images (margin "
        f"{cfg.margin_px:g} px) in {_MAX_TRIES} tries: widen --distance / --height-b, narrow "
        f"--yaw / --pitch / --roll, or lower --margin",
    )


def build_scene(cfg: SimConfig, camera_a: Camera, camera_b: Camera, rng: np.random.Generator) -> Scene:
    """Rigs, keyframes/control poses and frame times for ``cfg`` (seeded by ``rng``).

    Every keyframe (static) or control pose (smooth) has all four LEDs
    inside both images with ``cfg.margin_px`` to spare and within 80 deg of
    the LEDs' axes. Between control poses of the smooth model an LED may
    rarely leave the view; :func:`project_leds` reports it per frame.
    """
    L_a, R_a = rig_markers(cfg.baseline_a, cfg.offset_a, cfg.offset_a_dir)
    L_b, R_b = rig_markers(cfg.baseline_b, cfg.offset_b, cfg.offset_b_dir)
    rig_a = Rig(name="A", camera=camera_a, L=L_a, R=R_a)
    rig_b = Rig(name="B", camera=camera_b, L=L_b, R=R_b)
    n = cfg.frames
    fps = cfg.frame_rate
    dt = 1.0 / fps
    lead = 1.0  # the mocap take starts one second before the first frame
    t0 = lead - cfg.mocap_time_offset  # camera time of the first frame
    times = t0 + dt * np.arange(n)
    base_a = _sample_a(cfg, rng)
    span = times[-1] - t0 + max(cfg.camera_offset, 0.0)  # B's last image may come after A's

    def control(k):
        pa = _a_wobble(base_a, rng) if cfg.a_moving else base_a
        return pa, _draw_valid(cfg, rig_a, rig_b, pa, rng, f"pose {k}")

    if cfg.motion == "static":
        K = n
        period = dt
    elif cfg.speed is None:
        period = cfg.motion_period
        K = int(math.ceil(span / period)) + 2
    else:
        period, ctrl = _period_for_speed(cfg.speed, span, control)
        a_params, b_params = (np.array(x) for x in zip(*ctrl))
        K = 0
    if K:
        a_params = np.empty((K, 6))
        b_params = np.empty((K, 6))
        for k in range(K):
            a_params[k], b_params[k] = control(k)
    traj = Trajectory(kind=cfg.motion, t0=t0, dt=dt, period=period, a_params=a_params, b_params=b_params)
    names = tuple(f"{k:06d}" for k in range(n))
    return Scene(config=cfg, rig_a=rig_a, rig_b=rig_b, trajectory=traj, frame_times=times, frame_names=names)


def _period_for_speed(speed: float, span: float, control) -> tuple[float, list]:
    """Smooth motion at a given mean relative speed: the control poses are drawn one at a time and
    the period between them is set so that B's camera moves, relative to A's, at ``speed`` m/s on
    average over the spline drawn so far; drawing stops when the spline covers ``span`` seconds."""
    ctrl = [control(k) for k in range(4)]
    while True:
        v_s = relative_speeds(np.array([c[0] for c in ctrl]), np.array([c[1] for c in ctrl]))[0]
        period = v_s / speed
        need = int(math.ceil(span / period)) + 2
        if len(ctrl) >= need:
            return period, ctrl
        ctrl += [control(k) for k in range(len(ctrl), need)]


def relative_speeds(a_params: np.ndarray, b_params: np.ndarray, samples_per_span: int = 50) -> tuple[float, float]:
    """Mean linear (m per unit) and angular (rad per unit) speed of B relative to A along the smooth
    spline through these control poses, per unit of the spline parameter (one control period)."""
    M = a_params.shape[0]
    s = np.linspace(0.0, M - 1, samples_per_span * (M - 1) + 1)
    R_wa, t_wa, R_wb, t_wb = poses_from_params(_bspline(a_params, s), _bspline(b_params, s))
    R_aw, t_aw = invert_pose(R_wa, t_wa)
    R_ab, t_ab = compose_poses(R_aw, t_aw, R_wb, t_wb)
    ds = s[1] - s[0]
    v = np.linalg.norm(np.diff(t_ab, axis=0), axis=1) / ds
    dR = np.einsum("nji,njk->nik", R_ab[:-1], R_ab[1:])
    w = np.arccos(np.clip((np.trace(dR, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)) / ds
    return float(v.mean()), float(w.mean())
