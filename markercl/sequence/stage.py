"""The sequence stage of ``markercl solve --sequence``: per-pair results in, smoothed rows out.

:class:`SequenceStage` follows the frame loop (:mod:`markercl.frameloop`): detection and the
per-pair solve still run in parallel workers; their :class:`~markercl.pipeline.FrameResult`
objects arrive here in frame order and leave, in the same order, with the smoothed pose.

Tracks:

* a track starts at a frame with an ``ok`` per-pair pose (all four LEDs): its first node starts
  from the per-pair closed form and refinement;
* every later frame with LED pixels is a node at its timestamp; its pixels are the four
  labelled LEDs of an ``ok`` selection, or else every blob the track can label: for each image,
  the blobs are matched to the LEDs' predicted pixels (the newest node moved on at constant
  velocity to that image's own time), nearest first, within a gate of
  :data:`GATE_CHI2` (the predicted and measured pixel covariance), and only when the match is
  clearly nearer one LED than the other (a lone LED gets its L/R label from the track);
* a frame whose last contributing frame is more than ``max_gap`` seconds back ends the track
  (its nodes are emitted) and may start a new one.

Output of a node: its pose at the frame's ``timestamp`` (rig A's image time, or B's when A's is
unknown), the smoother's covariance, ``n_leds`` the LED pixels it used (robust inliers), status
``ok`` (4) or ``partial`` (1-3). Frames that no track carries keep their per-pair row.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from markercl.errors import MarkerclError
from markercl.rig import Rig
from markercl.sequence.smoother import FixedLagSmoother, Observation, SmoothedNode

if TYPE_CHECKING:
    from markercl.pipeline import FrameResult
    from markercl.sequence.gtsam_smoother import GtsamSmoother

__all__ = [
    "SequenceOptions",
    "SequenceStage",
    "SequenceSummary",
    "DEFAULT_MOTION_NOISE",
    "GATE_CHI2",
    "make_smoother",
]

#: motion prior: angular (rad/s^2/sqrt(Hz)) and linear (m/s^2/sqrt(Hz)) acceleration noise
#: densities; their squares are the white-noise power spectral densities q_rot, q_pos
DEFAULT_MOTION_NOISE = (1.0, 1.0)
GATE_CHI2 = 13.8  # chi-square, 2 dof, 99.9 %: a blob this far (Mahalanobis) from an LED's prediction is not it
LABEL_RATIO = 4.0  # a blob is labelled only if its chi-square to the other LED is this many times larger
AUTO_FRAMES = 60  # --motion-noise auto: frames looked at before the first track starts


@dataclass(frozen=True)
class SequenceOptions:
    """Options of ``markercl solve --sequence`` (docs/sequence.md).

    Attributes:
        lag: later frames a pose waits for (the fixed lag).
        max_gap: seconds without LEDs that end a track.
        motion_noise: ``(angular, linear)`` acceleration noise densities
            (rad/s^2/sqrt(Hz), m/s^2/sqrt(Hz)), or ``"auto"``: estimated from the per-pair poses
            of the first :data:`AUTO_FRAMES` frames.
        robust_scale: Cauchy scale of the pixel residuals, in standard deviations.
        smoother: ``gtsam`` (iSAM2, the default when the package is installed), ``scipy``
            (``least_squares``, slower) or ``auto``.
    """

    lag: int = 10
    max_gap: float = 0.5
    motion_noise: tuple[float, float] | str = DEFAULT_MOTION_NOISE
    robust_scale: float = 3.0
    smoother: str = "auto"

    def __post_init__(self):
        if not (isinstance(self.lag, int) and self.lag >= 0):
            raise MarkerclError(f"--lag must be a whole number of frames >= 0, got {self.lag!r}")
        if not (math.isfinite(self.max_gap) and self.max_gap > 0):
            raise MarkerclError(f"--max-gap must be a positive number of seconds, got {self.max_gap!r}")
        if self.motion_noise != "auto":
            mn = tuple(self.motion_noise)
            if len(mn) != 2 or not all(math.isfinite(x) and x > 0 for x in mn):
                raise MarkerclError(
                    f"--motion-noise must be 'auto' or two positive numbers ANGULAR,LINEAR, got {self.motion_noise!r}"
                )
        if self.smoother not in ("auto", "gtsam", "scipy"):
            raise MarkerclError(f"--smoother must be auto, gtsam or scipy, got {self.smoother!r}")

    def settings(self) -> str:
        """What decides the rows (for ``--resume``), one ``key=value`` per line."""
        return (
            f"sequence_lag={self.lag}\nsequence_max_gap={self.max_gap}\n"
            f"sequence_motion_noise={self.motion_noise}\nsequence_robust_scale={self.robust_scale}\n"
        )


def make_smoother(
    rig_a: Rig, rig_b: Rig, options: SequenceOptions, q_rot: float, q_pos: float
) -> FixedLagSmoother | GtsamSmoother:
    """A fresh smoother for one track: GTSAM's when asked for (or installed, with ``auto``), else scipy's."""
    from markercl.sequence.gtsam_smoother import GtsamSmoother, gtsam_available

    kind = options.smoother
    if kind == "auto":
        kind = "gtsam" if gtsam_available() else "scipy"
    if kind == "gtsam":
        return GtsamSmoother(
            rig_a, rig_b, q_rot, q_pos, lag=options.lag, robust_scale=options.robust_scale, max_gap=options.max_gap
        )
    return FixedLagSmoother(rig_a, rig_b, q_rot, q_pos, lag=options.lag, robust_scale=options.robust_scale)


@dataclass
class SequenceSummary:
    """What the sequence stage did: tracks, frames it carried, partial frames, the motion noise."""

    tracks: int = 0
    carried: int = 0
    partial: int = 0
    motion_noise: tuple[float, float] | None = None
    motion_noise_estimated: bool = False
    smoother: str = ""

    def text(self) -> str:
        """One line: tracks, frames carried (partial), the smoother and the motion noise."""
        mn = self.motion_noise
        src = "estimated from the data" if self.motion_noise_estimated else "given"
        mn_text = (
            "" if mn is None else f"; motion noise {mn[0]:.3g} rad/s^2/sqrt(Hz), {mn[1]:.3g} m/s^2/sqrt(Hz) ({src})"
        )
        return (
            f"sequence: {self.tracks} track{'s' if self.tracks != 1 else ''}, {self.carried} frames carried "
            f"({self.partial} partial), smoother {self.smoother}{mn_text}"
        )


@dataclass
class _Pending:
    res: object  # FrameResult
    node: bool = False
    final: object | None = None


def _finite(x) -> bool:
    return x is not None and bool(np.all(np.isfinite(x)))


@dataclass
class SequenceStage:
    """Smooth the per-pair results of a run (module docstring).

    Args:
        rig_a, rig_b: the rigs.
        options: :class:`SequenceOptions`.
        emit: called with each finished :class:`~markercl.pipeline.FrameResult`, in frame order.
        sigma_px: pixel noise for every LED (``--sigma-px``), else the detector's per-blob value.
        on_node: called with each smoothed :class:`~markercl.pipeline.FrameResult` as it is
            emitted (the rerun logger), or ``None``.
        replay: frames a resumed run gives again only to rebuild the track (their rows were
            written before): processed, not emitted.
    """

    rig_a: Rig
    rig_b: Rig
    options: SequenceOptions
    emit: Callable
    sigma_px: float | None = None
    on_node: Callable | None = None
    replay: set = field(default_factory=set)
    summary: SequenceSummary = field(default_factory=SequenceSummary)

    def __post_init__(self):
        self.pending: deque[_Pending] = deque()
        self.smoother = None
        self.last_meas_time: float | None = None
        self._noise: tuple[float, float] | None = None
        self._warmup: list | None = None
        if self.options.motion_noise == "auto":
            self._warmup = []
        else:
            self._set_noise(tuple(self.options.motion_noise), estimated=False)

    # ------------------------------------------------------------ in and out
    def push(self, res: FrameResult) -> None:
        """The next frame's per-pair :class:`~markercl.pipeline.FrameResult` (frame order)."""
        if self._warmup is not None:
            self._warmup.append(res)
            if len(self._warmup) >= AUTO_FRAMES:
                self._end_warmup()
            return
        self._push(res)

    def close(self) -> None:
        """The run ends: every waiting frame is finished and emitted."""
        if self._warmup is not None:
            self._end_warmup()
        self._end_track()
        self._release()

    def _end_warmup(self) -> None:
        from markercl.sequence.noise import estimate_motion_noise

        frames, self._warmup = self._warmup, None
        est = estimate_motion_noise(frames)
        self._set_noise(est if est is not None else DEFAULT_MOTION_NOISE, estimated=est is not None)
        for res in frames:
            self._push(res)

    def _set_noise(self, noise: tuple[float, float], estimated: bool) -> None:
        self._noise = (float(noise[0]), float(noise[1]))
        self.summary.motion_noise = self._noise
        self.summary.motion_noise_estimated = estimated

    def _push(self, res) -> None:
        p = _Pending(res)
        self.pending.append(p)
        t = res.timestamp
        if t is None or not math.isfinite(t):
            self._end_track()  # a frame without a time cannot be placed on the track
            p.final = self._unsmoothed(res)
            self._release()
            return
        if self.smoother is not None and (
            t - self.last_meas_time > self.options.max_gap or t <= self.smoother.last_time
        ):
            self._end_track()
        if self.smoother is None:
            if res.ok and _finite(res.uv_a) and _finite(res.uv_b):
                self._start_track(p)
            else:
                p.final = self._unsmoothed(res)
        else:
            obs = self._observations(res)
            if obs:
                p.node = True
                self._finish(self.smoother.add(p, t, obs))
                self.last_meas_time = t
            else:
                p.final = self._unsmoothed(res)
        self._release()

    def _release(self) -> None:
        while self.pending and self.pending[0].final is not None:
            final = self.pending.popleft().final
            if final.frame not in self.replay:
                self.emit(final)

    # ------------------------------------------------------------ tracks
    def _start_track(self, p: _Pending) -> None:
        q_rot, q_pos = (x * x for x in self._noise)
        self.smoother = make_smoother(self.rig_a, self.rig_b, self.options, q_rot, q_pos)
        self.summary.smoother = type(self.smoother).__name__
        self.summary.tracks += 1
        p.node = True
        res = p.res
        self._finish(self.smoother.add(p, res.timestamp, self._observations(res), pose=(res.R_ab, res.t_ab)))
        self.last_meas_time = res.timestamp

    def _end_track(self) -> None:
        if self.smoother is not None:
            self._finish(self.smoother.flush())
            self.smoother = None
            self.last_meas_time = None

    def _finish(self, nodes: list[SmoothedNode]) -> None:
        for n in nodes:
            p: _Pending = n.key
            p.final = self._smoothed(p.res, n)
            if self.on_node is not None and p.final.has_pose and p.final.frame not in self.replay:
                self.on_node(p.final)

    # ------------------------------------------------------------ rows
    def _unsmoothed(self, res):
        n = 4 if res.has_pose else 0
        return replace(res, n_leds=n)

    def _smoothed(self, res, node: SmoothedNode):
        n = node.n_inliers
        if n == 0:
            detail = "the track rejects every LED pixel of this frame" + (f"; {res.detail}" if res.detail else "")
            status = res.status if res.status != "ok" else "inconsistent"
            return replace(res, status=status, detail=detail, R_ab=None, t_ab=None, covariance=None, n_leds=0)
        counted = res.frame not in self.replay
        self.summary.carried += counted
        used = {(o.camera, o.marker) for o, ok in zip(node.observations, node.inlier) if ok}
        if n == 4:
            status, detail = "ok", ""
        else:
            self.summary.partial += counted
            missing = [f"{'AB'[c]}:{'LR'[m]}" for c in (0, 1) for m in (0, 1) if (c, m) not in used]
            status = "partial"
            detail = f"{n} of 4 LEDs (no {', '.join(missing)})" + (
                f"; per pair: {res.status}" if res.status != "ok" else ""
            )
        return replace(
            res,
            status=status,
            detail=detail,
            R_ab=node.R,
            t_ab=node.p,
            covariance=node.pose_covariance_left(),
            residual_px=node.residual_px,
            n_leds=n,
        )

    # ------------------------------------------------------------ observations
    def _sigma(self, s) -> float:
        if self.sigma_px is not None:
            return float(self.sigma_px)
        s = float(s)
        return s if math.isfinite(s) and s > 0 else 0.3

    def _observations(self, res) -> list[Observation]:
        t_a = res.time_a if res.time_a is not None else res.timestamp
        t_b = res.time_b if res.time_b is not None else res.timestamp
        times = (t_a, t_b)
        sel = res.selection
        sig = res.led_sigma if res.led_sigma is not None else np.full((2, 2), np.nan)
        uv = (res.uv_a, res.uv_b)
        labelled = res.ok or (sel is not None and sel.ok)
        if labelled and _finite(uv[0]) and _finite(uv[1]):
            return [
                Observation(c, m, np.asarray(uv[c][m], dtype=np.float64), self._sigma(sig[c][m]), times[c])
                for c in (0, 1)
                for m in (0, 1)
            ]
        if self.smoother is None:
            return []
        if sel is None and uv[0] is not None and uv[1] is not None:
            # labelled centroids (--centroids): the LEDs that are there, with their given labels
            return [
                Observation(c, m, np.asarray(uv[c][m], dtype=np.float64), self._sigma(sig[c][m]), times[c])
                for c in (0, 1)
                for m in (0, 1)
                if np.all(np.isfinite(uv[c][m]))
            ]
        out = []
        for c, (blobs, bsig) in enumerate(((res.blobs_a, res.blob_sigma_a), (res.blobs_b, res.blob_sigma_b))):
            if blobs is None or len(blobs) == 0:
                continue
            if bsig is None:
                bsig = np.full(len(blobs), np.nan)
            for m, i in _associate(self.smoother, c, times[c], np.asarray(blobs), np.asarray(bsig), self._sigma):
                out.append(Observation(c, m, np.asarray(blobs[i], dtype=np.float64), self._sigma(bsig[i]), times[c]))
        return out


def _associate(smoother, camera: int, t: float, blobs: np.ndarray, sig: np.ndarray, sigma_of) -> list[tuple[int, int]]:
    """``(marker, blob index)`` pairs: the blobs of one image labelled by the track's prediction."""
    pred, C = smoother.predicted_pixels(camera, t)
    if not np.all(np.isfinite(pred)):
        return []
    s2 = np.array([sigma_of(x) ** 2 for x in sig])
    d = blobs[None, :, :] - pred[:, None, :]  # (2 LEDs, M blobs, 2)
    S = C[:, None, :, :] + s2[None, :, None, None] * np.eye(2)
    chi2 = np.einsum("lmi,lmij,lmj->lm", d, np.linalg.inv(S), d)
    pairs = []
    used_led, used_blob = set(), set()
    for flat in np.argsort(chi2, axis=None):
        m, i = np.unravel_index(flat, chi2.shape)
        if chi2[m, i] > GATE_CHI2:
            break
        if m in used_led or i in used_blob:
            continue
        if chi2[1 - m, i] < LABEL_RATIO * chi2[m, i]:
            continue  # as near the other LED's prediction: no label for this blob
        pairs.append((int(m), int(i)))
        used_led.add(m)
        used_blob.add(i)
    return pairs
