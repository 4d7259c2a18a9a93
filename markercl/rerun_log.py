"""Logging to the rerun viewer: the only module of markercl that talks to rerun.

It walks the results the pipeline and the evaluation already computed
(:class:`markercl.pipeline.FrameResult`, the evaluation result) and never
does math beyond placing things for display.

Entity paths (constants below) mirror the scene, in rig A's camera frame
(OpenCV: x right, y down, z forward; ``docs/conventions.md``)::

    world                              view coordinates RDF
    world/rig_a                        rig A at the origin (static)
    world/rig_a/camera                 pinhole from A's calibration (static)
    world/rig_a/camera/image           A's image (shows B's LEDs)
    world/rig_a/camera/image/blobs     every candidate blob found in it
    world/rig_a/camera/image/leds      the chosen two, labelled B.L / B.R
    world/rig_a/rod                    A's rod and LEDs (static)
    world/rig_b                        rig B at the estimated pose (R_ab, t_ab) per frame
    world/rig_b/camera, .../image ...  as for A
    world/rays/a, world/rays/b         the four rays to the LEDs
    world/trajectory/<block>           B's camera centre so far: frames in blocks of 100, each block
                                       re-logged as it grows, so the latest value shows the path so far

and, for ``markercl evaluate --rrd`` (:func:`log_evaluation`; rig A's frame after the alignment)::

    world/truth/track                  the whole mocap trajectory of B's camera (static points)
    world/truth/rig_b                  B at its true pose, per evaluated frame
    world/estimate/rig_b               B at its estimated pose, per evaluated frame
    world/estimate/trajectory/<block>  the estimated positions so far (blocks as above)
    world/error                        a line from the true to the estimated position
    errors/position_mm, errors/orientation_deg, errors/distance_m, errors/inlier   time series
    metrics/residual_px, metrics/sigma_pos_m, metrics/sigma_rot_rad, metrics/range_m,
    metrics/ok                         time series
    log/status                         per-frame status text

and, for ``markercl solve --sequence`` (:meth:`RerunLogger.log_smoothed`, at each frame's row and
time, beside the per-pair poses above)::

    world/smoothed/rig_b               B at its smoothed pose
    world/smoothed/trajectory/<block>  the smoothed positions so far
    world/smoothed/uncertainty         the 3-sigma ellipsoid of B's position (the smoother's covariance)
    metrics/smoothed_sigma_pos_m, metrics/n_leds   time series

Timelines: ``frame`` (sequence: the row number) and, where timestamps exist,
``time`` (seconds).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from markercl.rig import Rig

if TYPE_CHECKING:
    from markercl.evaluation.pipeline import EvaluationResult
    from markercl.pipeline import FrameResult

__all__ = ["RerunLogger", "ENTITY", "APP_ID", "log_evaluation", "evaluation_blueprint"]

APP_ID = "markercl"

ENTITY = {
    "world": "world",
    "rig_a": "world/rig_a",
    "rig_b": "world/rig_b",
    "cam_a": "world/rig_a/camera",
    "cam_b": "world/rig_b/camera",
    "img_a": "world/rig_a/camera/image",
    "img_b": "world/rig_b/camera/image",
    "blobs_a": "world/rig_a/camera/image/blobs",
    "blobs_b": "world/rig_b/camera/image/blobs",
    "leds_a": "world/rig_a/camera/image/leds",
    "leds_b": "world/rig_b/camera/image/leds",
    "rod_a": "world/rig_a/rod",
    "rod_b": "world/rig_b/rod",
    "rays_a": "world/rays/a",
    "rays_b": "world/rays/b",
    "trajectory": "world/trajectory",
    "truth_track": "world/truth/track",
    "truth_rig_b": "world/truth/rig_b",
    "est_rig_b": "world/estimate/rig_b",
    "est_traj": "world/estimate/trajectory",
    "error_line": "world/error",
    "residual": "metrics/residual_px",
    "sigma_pos": "metrics/sigma_pos_m",
    "sigma_rot": "metrics/sigma_rot_rad",
    "range": "metrics/range_m",
    "ok": "metrics/ok",
    "status": "log/status",
    "err_pos": "errors/position_mm",
    "err_rot": "errors/orientation_deg",
    "err_dist": "errors/distance_m",
    "err_inlier": "errors/inlier",
    "smooth_rig_b": "world/smoothed/rig_b",
    "smooth_traj": "world/smoothed/trajectory",
    "smooth_ellipsoid": "world/smoothed/uncertainty",
    "smooth_sigma_pos": "metrics/smoothed_sigma_pos_m",
    "n_leds": "metrics/n_leds",
}

_COL_A = (66, 135, 245)
_COL_B = (245, 130, 48)
_COL_L = (230, 50, 50)
_COL_R = (40, 200, 70)
_COL_BLOB = (180, 180, 180)
_COL_TRUTH = (120, 120, 255)
_COL_SMOOTH = (200, 60, 200)


def blueprint() -> rrb.Blueprint:
    """The layout: both images on the left, the 3D scene in the middle, time series on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin=ENTITY["img_a"], name="camera A (sees B's LEDs)"),
                rrb.Spatial2DView(origin=ENTITY["img_b"], name="camera B (sees A's LEDs)"),
            ),
            rrb.Spatial3DView(origin=ENTITY["world"], name="scene, rig A's camera frame"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=ENTITY["residual"], name="residual (px)"),
                rrb.TimeSeriesView(origin=ENTITY["range"], name="range (m)"),
                rrb.TimeSeriesView(
                    contents=[ENTITY["sigma_pos"], ENTITY["sigma_rot"], ENTITY["smooth_sigma_pos"]],
                    name="1-sigma (m, rad)",
                ),
                rrb.TextLogView(origin="log", name="status"),
            ),
            column_shares=[1, 2, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        # follow the newest frame: a live run shows the latest, a saved one opens at its end
        rrb.TimePanel(state="expanded", timeline="frame", play_state="following"),
    )


def display_jpeg(img: np.ndarray) -> bytes:
    """A JPEG for display: low-exposure LED images are stretched (gain to the
    brightest pixel, gamma 0.5) so that the spots and the clutter show."""
    import cv2

    a = img.astype(np.float32)
    top = float(a.max()) if a.size else 1.0
    a = np.sqrt(np.clip(a / max(top, 1e-6), 0.0, 1.0)) * 255.0
    ok, buf = cv2.imencode(".jpg", a.astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 90])
    return buf.tobytes() if ok else b""


_BLOCK = 100  # points per entity of a path logged as it grows


def _append_path(rec: rr.RecordingStream, pts: list, ent: str, p, colour, radius: float) -> None:
    """Append ``p`` to the path ``pts`` logged at ``ent``: the current block of points is re-logged,
    so at any time cursor the latest values of all blocks draw the path so far (points, not lines:
    the simulator's and the paper's tripod poses do not form a path)."""
    pts.append(np.asarray(p, dtype=np.float64))
    k = (len(pts) - 1) // _BLOCK
    rec.log(f"{ent}/{k:05d}", rr.Points3D(np.array(pts[k * _BLOCK :]), colors=colour, radii=radius))


VIEWER_PORT = 9876  # where a spawned viewer listens (rerun's default)
SPAWN_WAIT_S = 6.0  # how long a spawned viewer may take to listen before the run goes on without it
CONNECT_WAIT_S = 2.0  # how long --connect waits for a TCP connection to the viewer
CLOSE_WAIT_S = 10.0  # how long closing waits for a viewer to take the last data


def _port_open(host: str, port: int, timeout: float = 0.5) -> bool:
    import socket

    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def _viewer_executable() -> str | None:
    import shutil
    import sys

    exe = shutil.which("rerun")
    if exe is None:  # the venv's bin folder need not be on PATH
        beside = Path(sys.executable).with_name("rerun")
        exe = str(beside) if beside.is_file() else None
    return exe


def _spawn_problem() -> str | None:
    """Start a viewer on :data:`VIEWER_PORT` (or use the one listening there); why not, or None.

    The viewer is started as its own process (``rerun --port ...``, as ``rr.spawn`` does) and watched:
    one that exits (no usable display) or does not listen within :data:`SPAWN_WAIT_S` is reported at
    once, instead of after rerun's own wait and a failed flush at the end of the run.
    """
    import os
    import subprocess
    import sys
    import time

    if _port_open("127.0.0.1", VIEWER_PORT):
        return None  # a viewer is running already: stream to it
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (neither DISPLAY nor WAYLAND_DISPLAY is set), so no viewer can open"
    exe = _viewer_executable()
    if exe is None:
        return "the rerun viewer ('rerun', installed with rerun-sdk) is not on PATH"
    try:
        proc = subprocess.Popen(
            [exe, "--port", str(VIEWER_PORT), "--memory-limit", "75%", "--expect-data-soon"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env={**os.environ, "RERUN_APP_ONLY": "true"},
            start_new_session=True,  # the viewer outlives the run, as rr.spawn's does
        )
    except OSError as exc:
        return f"the viewer did not start ({exc.strerror or exc})"
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or ""
    deadline = time.monotonic() + SPAWN_WAIT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return f"the viewer exited at once (code {proc.returncode}; is the display {display!r} usable?)"
        if _port_open("127.0.0.1", VIEWER_PORT):
            time.sleep(0.5)  # one without a usable display may listen for a moment, then exit
            if proc.poll() is None:
                return None
            return f"the viewer exited at once (code {proc.returncode}; is the display {display!r} usable?)"
        time.sleep(0.1)
    return f"the viewer did not listen on port {VIEWER_PORT} within {SPAWN_WAIT_S:.0f} s"


def _connect_problem(addr: str) -> str | None:
    """Why nothing can be streamed to ``addr`` (``rerun+http://host:port/proxy``), or None."""
    import re

    m = re.match(r"^(?:rerun(?:\+https?)?|https?)://(\[[^\]]+\]|[^/:]+)(?::(\d+))?", addr.strip())
    if m is None:
        return f"cannot read the address {addr!r} (expected e.g. rerun+http://127.0.0.1:{VIEWER_PORT}/proxy)"
    host, port = m.group(1).strip("[]"), int(m.group(2) or VIEWER_PORT)
    if not _port_open(host, port, timeout=CONNECT_WAIT_S):
        return f"nothing listens at {host}:{port} (start the viewer first: rerun)"
    return None


def _recording(
    name: str, rrd, spawn: bool, connect: str | None, bp: rrb.Blueprint
) -> tuple[rr.RecordingStream | None, list[str]]:
    """A recording stream with its sinks (file, spawned viewer, running viewer) and layout, and warnings.

    A viewer that cannot be spawned or reached is a warning, not an error: the run goes on with the
    other sinks, or without a recording (None) when there is none left.
    """
    rec = rr.RecordingStream(APP_ID, recording_id=None)
    rec.send_recording_name(name)
    sinks = []
    warnings = []
    if rrd is not None:
        Path(rrd).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(rrd)))
    if spawn:
        problem = _spawn_problem()
        if problem is None:
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"))
        else:
            warnings.append(f"--spawn: {problem}; going on without a viewer" + _keep_hint(rrd))
    if connect is not None:
        problem = _connect_problem(connect)
        if problem is None:
            sinks.append(rr.GrpcSink(connect))
        else:
            warnings.append(f"--connect {connect}: {problem}; going on without streaming" + _keep_hint(rrd))
    if not sinks:
        if rrd is None and not spawn and connect is None:
            raise ValueError("a rerun recording needs at least one of rrd, spawn, connect")
        return None, warnings
    rec.set_sinks(*sinks)
    rec.send_blueprint(bp)
    return rec, warnings


def _keep_hint(rrd) -> str:
    return "" if rrd is not None else " (add --rrd FILE to save the recording and open it later: rerun FILE)"


def _close(rec: rr.RecordingStream) -> list[str]:
    """Flush and disconnect, waiting at most :data:`CLOSE_WAIT_S` for a viewer; warnings."""
    out = []
    try:
        rec.flush(timeout_sec=CLOSE_WAIT_S)
    except Exception as exc:  # a viewer that went away: its part of the recording is lost, not the run
        out.append(f"rerun: not all data reached the viewer within {CLOSE_WAIT_S:.0f} s ({exc})")
    rec.disconnect()
    return out


class RerunLogger:
    """Streams a run to rerun: to an ``.rrd`` file, a spawned viewer, and/or a running viewer.

    Args:
        rig_a, rig_b: the rigs (logged once, static).
        rrd: save the recording to this file.
        spawn: start a viewer and stream to it.
        connect: stream to a running viewer at this address (``rerun+http://host:port/proxy``).
        name: the recording's name.
    """

    def __init__(
        self,
        rig_a: Rig,
        rig_b: Rig,
        *,
        rrd: str | Path | None = None,
        spawn: bool = False,
        connect: str | None = None,
        name: str = "markercl",
    ):
        self.rig_a, self.rig_b = rig_a, rig_b
        self.rec, self.warnings = _recording(name, rrd, spawn, connect, blueprint())
        self._row = 0
        self._traj: dict[str, list[np.ndarray]] = {}
        self._rows: dict[str, int] = {}  # frame -> its row, for the smoothed poses that come later
        if self.rec is not None:
            self._log_static()

    # ------------------------------------------------------------- static
    def _log_rig(self, rig: Rig, ent_cam: str, ent_rod: str, colour) -> None:
        cam = rig.camera
        w, h = cam.size if cam.size is not None else (int(round(2 * cam.cx + 1)), int(round(2 * cam.cy + 1)))
        self.rec.log(
            ent_cam,
            rr.Pinhole(
                image_from_camera=cam.K,
                resolution=[w, h],
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.3,
                color=colour,
            ),
            static=True,
        )
        F = rig.foot_point
        strips = [np.stack([rig.L, rig.R])]
        if not rig.is_collinear:
            strips.append(np.stack([F, np.zeros(3)]))  # the camera's offset from the rod
        self.rec.log(ent_rod, rr.LineStrips3D(strips, colors=[colour] * len(strips), radii=0.008), static=True)
        self.rec.log(
            f"{ent_rod}/leds",
            rr.Points3D(
                np.stack([rig.L, rig.R]),
                colors=[_COL_L, _COL_R],
                radii=0.025,
                labels=[f"{rig.name}.L", f"{rig.name}.R"],
            ),
            static=True,
        )

    def _log_static(self) -> None:
        self.rec.log(ENTITY["world"], rr.ViewCoordinates.RDF, static=True)
        self._log_rig(self.rig_a, ENTITY["cam_a"], ENTITY["rod_a"], _COL_A)
        self._log_rig(self.rig_b, ENTITY["cam_b"], ENTITY["rod_b"], _COL_B)
        for ent, name in (
            (ENTITY["residual"], "residual px"),
            (ENTITY["sigma_pos"], "sigma position m"),
            (ENTITY["sigma_rot"], "sigma orientation rad"),
            (ENTITY["range"], "range m"),
            (ENTITY["smooth_sigma_pos"], "smoothed sigma position m"),
            (ENTITY["n_leds"], "LEDs used"),
        ):
            self.rec.log(ent, rr.SeriesLines(names=name), static=True)

    # ------------------------------------------------------------- per frame
    def _set_time(self, row: int, timestamp: float | None) -> None:
        self.rec.set_time("frame", sequence=row)
        if timestamp is not None and np.isfinite(timestamp):
            self.rec.set_time("time", duration=float(timestamp))

    def log_frame(self, res: FrameResult) -> None:
        """Log one :class:`markercl.pipeline.FrameResult` (nothing when no sink could be opened)."""
        if self.rec is None:
            return
        self._set_time(self._row, res.timestamp)
        self._rows[res.frame] = self._row
        self._row += 1
        for jpeg, ent in ((res.jpeg_a, ENTITY["img_a"]), (res.jpeg_b, ENTITY["img_b"])):
            if jpeg:
                self.rec.log(ent, rr.EncodedImage(contents=jpeg, media_type="image/jpeg"))
        for blobs, ent in ((res.blobs_a, ENTITY["blobs_a"]), (res.blobs_b, ENTITY["blobs_b"])):
            if blobs is not None:
                self.rec.log(ent, rr.Points2D(np.asarray(blobs).reshape(-1, 2), colors=_COL_BLOB, radii=6.0))
        for uv, ent, other in ((res.uv_a, ENTITY["leds_a"], "B"), (res.uv_b, ENTITY["leds_b"], "A")):
            if uv is None:
                self.rec.log(ent, rr.Clear(recursive=False))
                continue
            uv = np.asarray(uv, dtype=np.float64).reshape(2, 2)
            keep = np.all(np.isfinite(uv), axis=1)
            self.rec.log(
                ent,
                rr.Points2D(
                    uv[keep],
                    colors=[c for c, k in zip((_COL_L, _COL_R), keep) if k],
                    labels=[f"{other}.{m}" for m, k in zip("LR", keep) if k],
                    radii=4.0,
                    show_labels=True,
                ),
            )
        level = "INFO" if res.ok else "WARN"
        text = f"{res.frame}: {res.status}" + (f" ({res.detail})" if res.detail else "")
        self.rec.log(ENTITY["status"], rr.TextLog(text, level=level))
        self.rec.log(ENTITY["ok"], rr.Scalars(1.0 if res.ok else 0.0))
        if not res.ok:
            return
        R, t = np.asarray(res.R_ab), np.asarray(res.t_ab)
        self.rec.log(ENTITY["rig_b"], rr.Transform3D(translation=t, mat3x3=R))
        self._log_path(ENTITY["trajectory"], t, _COL_B)
        rng = float(np.linalg.norm(t))
        self.rec.log(ENTITY["range"], rr.Scalars(rng))
        if res.residual_px is not None:
            self.rec.log(ENTITY["residual"], rr.Scalars(res.residual_px))
        if res.sigma_pos_m is not None:
            self.rec.log(ENTITY["sigma_pos"], rr.Scalars(res.sigma_pos_m))
        if res.sigma_rot_rad is not None:
            self.rec.log(ENTITY["sigma_rot"], rr.Scalars(res.sigma_rot_rad))
        # rays from each camera to the other rig's LEDs, drawn to the estimated LEDs
        leds_b_in_a = (R @ self.rig_b.markers.T).T + t
        self.rec.log(
            ENTITY["rays_a"],
            rr.LineStrips3D([[np.zeros(3), p] for p in leds_b_in_a], colors=[_COL_L, _COL_R], radii=0.004),
        )
        self.rec.log(
            ENTITY["rays_b"],
            rr.LineStrips3D([[t, p] for p in self.rig_a.markers], colors=[_COL_L, _COL_R], radii=0.004),
        )

    def log_smoothed(self, res: FrameResult) -> None:
        """Log a smoothed :class:`markercl.pipeline.FrameResult` (``--sequence``) at its frame's row and
        time: B's pose, the path so far, and the 3-sigma ellipsoid of the position covariance."""
        row = self._rows.pop(res.frame, self._row)
        self._set_time(row, res.timestamp)
        R, t = np.asarray(res.R_ab), np.asarray(res.t_ab)
        self.rec.log(ENTITY["smooth_rig_b"], rr.Transform3D(translation=t, mat3x3=R))
        self._log_path(ENTITY["smooth_traj"], t, _COL_SMOOTH)
        if res.n_leds is not None:
            self.rec.log(ENTITY["n_leds"], rr.Scalars(float(res.n_leds)))
        if res.covariance is not None and np.all(np.isfinite(res.covariance)):
            C = 0.5 * (res.covariance[3:, 3:] + res.covariance[3:, 3:].T)
            val, vec = np.linalg.eigh(C)
            if np.linalg.det(vec) < 0:
                vec[:, 0] = -vec[:, 0]
            from markercl.geometry import quat_xyzw_from_matrix

            self.rec.log(
                ENTITY["smooth_ellipsoid"],
                rr.Ellipsoids3D(
                    centers=[t],
                    half_sizes=[3.0 * np.sqrt(np.maximum(val, 0.0))],
                    quaternions=[rr.Quaternion(xyzw=quat_xyzw_from_matrix(vec))],
                    colors=_COL_SMOOTH,
                ),
            )
            self.rec.log(ENTITY["smooth_sigma_pos"], rr.Scalars(float(np.sqrt(max(np.trace(C), 0.0)))))

    def _log_path(self, ent: str, p: np.ndarray, colour) -> None:
        _append_path(self.rec, self._traj.setdefault(ent, []), ent, p, colour, radius=0.015)

    def close(self) -> list[str]:
        """Flush and close the sinks; returns warnings (a viewer that did not take all the data)."""
        if self.rec is None:
            return []
        rec, self.rec = self.rec, None
        return _close(rec)


# ----------------------------------------------------------------- evaluation
def evaluation_blueprint() -> rrb.Blueprint:
    """The evaluation layout: the 3D scene (truth and estimate) left, error series right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=ENTITY["world"], name="truth (blue) and estimate (orange), rig A's frame"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=ENTITY["err_pos"], name="position error (mm)"),
                rrb.TimeSeriesView(origin=ENTITY["err_rot"], name="orientation error (deg)"),
                rrb.TimeSeriesView(origin=ENTITY["err_dist"], name="true distance (m)"),
            ),
            column_shares=[2, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline="frame", play_state="following"),
    )


def _axes(rec: rr.RecordingStream, ent: str, length: float) -> None:
    rec.log(
        ent, rr.Arrows3D(vectors=np.eye(3) * length, colors=[(230, 50, 50), (40, 200, 70), (66, 135, 245)]), static=True
    )


def log_evaluation(
    result: EvaluationResult,
    *,
    rrd: str | Path | None = None,
    spawn: bool = False,
    connect: str | None = None,
    name: str = "markercl evaluate",
) -> list[str]:
    """Log an evaluation (:class:`markercl.evaluation.pipeline.EvaluationResult`) to rerun.

    Everything is in rig A's camera frame after the alignment: the mocap track of
    B's camera (static), and for every evaluated frame the true and the estimated
    pose of B, the line between the two positions and the errors as time series,
    on the ``frame`` timeline (the row of the POSES file, the same numbers as
    ``markercl solve``'s recording) and, where the estimates have timestamps, ``time``.

    Returns:
        Warnings: a viewer that could not be spawned or reached (the rest is logged anyway).
    """
    rec, warnings = _recording(name, rrd, spawn, connect, evaluation_blueprint())
    if rec is None:
        return warnings
    rec.log(ENTITY["world"], rr.ViewCoordinates.RDF, static=True)
    track = np.asarray(result.track_t_ab, dtype=np.float64).reshape(-1, 3)
    track = track[np.all(np.isfinite(track), axis=1)]
    scale = float(np.median(np.linalg.norm(track, axis=1))) if len(track) else 1.0
    axis_len = max(0.05, 0.05 * scale)
    _axes(rec, ENTITY["rig_a"], axis_len)  # rig A's camera at the origin
    _axes(rec, ENTITY["truth_rig_b"], axis_len)  # moved by the per-frame transforms below
    _axes(rec, ENTITY["est_rig_b"], axis_len)
    if len(track):  # points, not a line: a mocap track may jump (tripods moved between takes)
        rec.log(ENTITY["truth_track"], rr.Points3D(track, colors=_COL_TRUTH, radii=0.006), static=True)
    for ent, nm in (
        (ENTITY["err_pos"], "position error mm"),
        (ENTITY["err_rot"], "orientation error deg"),
        (ENTITY["err_dist"], "true distance m"),
        (ENTITY["err_inlier"], "alignment inlier"),
    ):
        rec.log(ent, rr.SeriesLines(names=nm), static=True)
    est_pts: list[np.ndarray] = []
    for k in range(len(result.frame)):
        rec.set_time("frame", sequence=int(result.row[k]))
        ts = float(result.timestamp_s[k])
        if np.isfinite(ts):
            rec.set_time("time", duration=ts)
        R_t, t_t = np.asarray(result.R_true[k]), np.asarray(result.t_true[k])
        R_e, t_e = np.asarray(result.R_est[k]), np.asarray(result.t_est[k])
        if np.all(np.isfinite(R_t)):
            rec.log(ENTITY["truth_rig_b"], rr.Transform3D(translation=t_t, mat3x3=R_t))
        else:  # mocap without orientation: position only
            rec.log(ENTITY["truth_rig_b"], rr.Transform3D(translation=t_t))
        rec.log(ENTITY["est_rig_b"], rr.Transform3D(translation=t_e, mat3x3=R_e))
        rec.log(ENTITY["error_line"], rr.LineStrips3D([[t_t, t_e]], colors=(230, 50, 50), radii=0.003))
        _append_path(rec, est_pts, ENTITY["est_traj"], t_e, _COL_B, radius=0.04)
        rec.log(ENTITY["err_pos"], rr.Scalars(1e3 * float(result.position_error_m[k])))  # mm, as the terminal
        if np.isfinite(result.orientation_error_rad[k]):
            rec.log(ENTITY["err_rot"], rr.Scalars(float(np.degrees(result.orientation_error_rad[k]))))
        rec.log(ENTITY["err_dist"], rr.Scalars(float(result.distance_m[k])))
        rec.log(ENTITY["err_inlier"], rr.Scalars(1.0 if bool(result.inlier[k]) else 0.0))
    return warnings + _close(rec)
