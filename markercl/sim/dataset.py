"""Write a complete simulated dataset (``markercl simulate``).

:func:`simulate_dataset` is the one library call behind the command. It
streams: each frame pair is rendered, written and forgotten, and the
motion-capture take is generated and written in chunks, so memory stays flat
however many frames are asked for. The output layout and file formats are
documented in ``docs/simulator.md``; in short::

    OUT/dataset.yaml        rigs A/B (camera, images, markers, timestamps, mocap_body),
                            groundtruth, mocap, and a simulation: block (seed, options)
    OUT/cam_a.yaml, cam_b.yaml   calibrations (or in calib_dir)
    OUT/a/000000.png ...    rig A's camera images (they show B's LEDs)
    OUT/b/000000.png ...    rig B's camera images (they show A's LEDs)
    OUT/timestamps_a.csv, timestamps_b.csv   frame,timestamp
    OUT/groundtruth.csv     poses CSV: the true (R_ab, t_ab) per frame
    OUT/truth_centroids.csv frame,camera,marker,u,v,visible,reason,peak,sigma_px
    OUT/mocap.csv           OptiTrack Motive CSV (RigA, RigB)
    OUT/mocap_truth.yaml    true T_a_w, T_bodyb_b, T_bodya_a, clock offset

Random streams are derived from the seed per purpose (and per frame and
camera for the images), so files are byte-identical for a given seed and
options.
"""

from __future__ import annotations

import csv
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from markercl import __version__
from markercl.errors import CalibrationError, DatasetError
from markercl.io.calibration import load_camera, save_camera
from markercl.io.files import atomic_write_bytes
from markercl.io.motive import write_motive_csv_chunks
from markercl.io.poses import PoseTable, atomic_write_text, format_float, write_poses_csv
from markercl.sim.mocap import BODY_NAMES, mocap_sample_count, mocap_truth, random_mount, simulate_mocap
from markercl.sim.render import HotPixels, SensorNoise, Spots, compress_jpeg, random_distractors, render_image
from markercl.sim.scene import (
    Scene,
    SimConfig,
    SimOptionError,
    build_scene,
    led_relative_intensity,
    make_camera,
    project_leds,
)
from markercl.sim.writer import image_extension, write_image

__all__ = [
    "simulate_dataset",
    "SimulationResult",
    "render_frame",
    "FrameRender",
    "TRUTH_CENTROID_COLUMNS",
    "REFERENCE_DISTANCE_M",
]

TRUTH_CENTROID_COLUMNS = ("frame", "camera", "marker", "u", "v", "visible", "reason", "peak", "sigma_px")
REFERENCE_DISTANCE_M = 5.0  # --led-brightness is the on-axis peak at this distance
_OUR_FILES = (
    "dataset.yaml",
    "groundtruth.csv",
    "truth_centroids.csv",
    "timestamps_a.csv",
    "timestamps_b.csv",
    "mocap.csv",
    "mocap_truth.yaml",
    "cam_a.yaml",
    "cam_b.yaml",
)


@dataclass(frozen=True)
class SimulationResult:
    """What :func:`simulate_dataset` wrote.

    Attributes:
        path: the dataset folder; dataset_yaml: its ``dataset.yaml``.
        frames: frame pairs written.
        leds_visible: LED images rendered (of ``4 * frames``).
        leds_dropped: LEDs removed by ``drop_prob`` or hidden by ``occlude``.
        leds_out_of_view: LEDs outside an image, behind a camera or facing away.
        mocap_samples: rows of ``mocap.csv`` (0 without mocap).
        mocap_untracked: blank rows per body.
        bytes_written: total size of the files written.
    """

    path: Path
    dataset_yaml: Path
    frames: int
    leds_visible: int
    leds_dropped: int
    leds_out_of_view: int
    mocap_samples: int
    mocap_untracked: tuple
    bytes_written: int

    def summary(self) -> str:
        """One line: the folder, frame pairs, LED spots rendered (dropped, out of view), size, mocap samples."""
        mb = self.bytes_written / 1e6
        s = (
            f"{self.path}: {self.frames} frame pairs, {self.leds_visible} LED spots rendered "
            f"({self.leds_dropped} dropped, {self.leds_out_of_view} out of view), {mb:.1f} MB"
        )
        if self.mocap_samples:
            s += f"; mocap {self.mocap_samples} samples ({', '.join(map(str, self.mocap_untracked))} untracked)"
        return s


@dataclass(frozen=True, eq=False)
class FrameRender:
    """One frame pair: the images and the truth of their LEDs.

    Attributes:
        image_a, image_b: the two images.
        uv_px: ``(2, 2, 2)`` true projections ``[camera A/B, marker L/R]``.
        visible: ``(2, 2)`` bool; reason: ``(2, 2)`` ``ok``/``dropped``/``outside``/...
        peak: ``(2, 2)`` rendered peak (full-scale units, before clipping); sigma_px: ``(2, 2)``.
        R_ab, t_ab: the true pose at rig A's image time (rig B's image is taken
            ``camera_offset_ms`` later, from the pose at its own time).
        encoded: the JPEG files' bytes of the two images (``jpeg_quality``;
            the images are their decoded pixels), else ``(None, None)``.
    """

    image_a: np.ndarray
    image_b: np.ndarray
    uv_px: np.ndarray
    visible: np.ndarray
    reason: np.ndarray
    peak: np.ndarray
    sigma_px: np.ndarray
    R_ab: np.ndarray
    t_ab: np.ndarray
    encoded: tuple = (None, None)


def _noise(cfg: SimConfig) -> SensorNoise:
    return SensorNoise(
        full_well_e=cfg.full_well, read_noise=cfg.read_noise / 255.0, black_level=cfg.black_level / 255.0
    )


def _spot_sigma(cfg: SimConfig, fx: float, distance) -> np.ndarray:
    """Blur combined with the LED's image size (a disc of diameter D has sigma D/4); the blur alone for
    the ``disc`` profile (the disc is drawn)."""
    if cfg.led_profile == "disc":
        return np.full(np.shape(distance), float(cfg.led_blur_px))
    size_px = fx * cfg.led_size / np.asarray(distance, dtype=np.float64)
    return np.sqrt(cfg.led_blur_px**2 + (size_px / 4.0) ** 2)


def _peak_area(cfg: SimConfig, fx: float, distance) -> np.ndarray:
    """``flux / peak`` of an LED image: ``2 pi sigma^2`` for a Gaussian; for a disc of radius ``R``
    blurred by ``sigma``, ``pi R^2 / (1 - exp(-R^2 / 2 sigma^2))`` (its centre's value)."""
    s = _spot_sigma(cfg, fx, distance)
    if cfg.led_profile != "disc" or cfg.led_size == 0:
        return 2 * np.pi * s**2
    R = 0.5 * fx * cfg.led_size / np.asarray(distance, dtype=np.float64)
    return np.pi * R**2 / -np.expm1(-(R**2) / (2 * s**2))


def render_frame(scene: Scene, k: int, hot: tuple[HotPixels | None, HotPixels | None] = (None, None)) -> FrameRender:
    """Render frame pair ``k`` of ``scene`` (deterministic: ``default_rng([seed, 5, k, camera])``).

    The spot centre of each LED is its exact distorted projection; its flux
    falls with the distance squared and with the angle off the LED's axis
    (:func:`~markercl.sim.scene.led_relative_intensity`); its blur is
    ``led_blur_px`` combined with the emitter's image size.
    """
    cfg = scene.config
    t = scene.frame_times[k : k + 1]
    R_ab, t_ab = scene.trajectory.relative_at(t)
    R_ab, t_ab = R_ab[0], t_ab[0]
    view = project_leds(scene.rig_a, scene.rig_b, R_ab, t_ab)
    if cfg.camera_offset != 0.0:
        # rig B's image is taken later: it sees rig A's LEDs from the pose at B's own time
        R_b, t_b = scene.trajectory.relative_at(scene.frame_times_b[k : k + 1])
        view = _camera_views(view, project_leds(scene.rig_a, scene.rig_b, R_b[0], t_b[0]))
    bgr = cfg.led_bgr()  # [rig, L/R]
    color = cfg.is_color
    images, encoded = [], []
    visible = np.zeros((2, 2), dtype=bool)
    reason = view.reason.copy()
    peak = np.zeros((2, 2))
    sigma = np.zeros((2, 2))
    for ci, cam in enumerate(scene.cameras):
        rng = np.random.default_rng([cfg.seed, 5, k, ci])
        other = 1 - ci
        s = _spot_sigma(cfg, cam.fx, view.distance[ci])
        flux_ref = cfg.led_brightness * float(_peak_area(cfg, cam.fx, REFERENCE_DISTANCE_M))
        flux = (
            flux_ref
            * (REFERENCE_DISTANCE_M / view.distance[ci]) ** 2
            * led_relative_intensity(view.off_axis[ci], cfg.led_viewing_angle)
        )
        drop = rng.random(2) < cfg.drop_prob
        for m in range(2):
            if reason[ci, m] == "ok" and drop[m]:
                reason[ci, m] = "dropped"
        if cfg.occlude > 0:  # its own random stream: the other draws stay as they were
            orng = np.random.default_rng([cfg.seed, 7, k, ci])
            hide, which = orng.random() < cfg.occlude, int(orng.integers(2))
            if hide and reason[ci, which] == "ok":
                reason[ci, which] = "occluded"
        vis = reason[ci] == "ok"
        visible[ci] = vis
        sigma[ci] = s
        peak[ci] = flux / _peak_area(cfg, cam.fx, view.distance[ci])
        leds = Spots.make(
            view.uv_px[ci][vis],
            s[vis],
            flux=flux[vis],
            color_bgr=bgr[other][vis],
            label=tuple(f"{'AB'[other]}.{'LR'[m]}" for m in range(2) if vis[m]),
            **_extended(cfg, cam.fx, view.distance[ci][vis], rng),
        )
        lo, hi = cfg.distractors
        n_d = int(rng.integers(lo, hi + 1)) if hi > 0 else 0
        distract = random_distractors(
            rng,
            cam.width,
            cam.height,
            n_d,
            kinds=cfg.distractor_kinds,
            led_uv_px=leds.uv_px,
            led_flux=leds.flux,
            led_color_bgr=leds.color_bgr,
        )
        img = render_image(
            cam.width,
            cam.height,
            Spots.concat(leds, distract),
            background=cfg.background,
            noise=_noise(cfg),
            bit_depth=cfg.bit_depth,
            color=color,
            rng=rng,
            bloom=cfg.bloom,
            hot_pixels=hot[ci],
            column_bloom=cfg.column_bloom,
            column_bloom_up=cfg.column_bloom_up,
            gamma=cfg.gamma,
        )
        if cfg.jpeg_quality is not None:
            data, img = compress_jpeg(img, cfg.jpeg_quality)
            encoded.append(data)
        images.append(img)
    return FrameRender(
        image_a=images[0],
        image_b=images[1],
        uv_px=view.uv_px,
        visible=visible,
        reason=reason,
        peak=peak,
        sigma_px=sigma,
        R_ab=R_ab,
        t_ab=t_ab,
        encoded=tuple(encoded) if encoded else (None, None),
    )


def _camera_views(view_a, view_b):
    """Camera A's row of ``view_a`` and camera B's row of ``view_b`` (each image at its own time)."""
    from markercl.sim.scene import LedView

    pick = lambda x, y: np.stack([x[0], y[1]])  # noqa: E731
    return LedView(
        uv_px=pick(view_a.uv_px, view_b.uv_px),
        reason=pick(view_a.reason, view_b.reason),
        distance=pick(view_a.distance, view_b.distance),
        off_axis=pick(view_a.off_axis, view_b.off_axis),
        depth=pick(view_a.depth, view_b.depth),
    )


def _extended(cfg: SimConfig, fx: float, distance: np.ndarray, rng: np.random.Generator) -> dict:
    """The extended-source fields of one image's LEDs (:class:`~markercl.sim.render.Spots`): the
    ``disc`` profile's emitter, the halo, defocus and one motion streak shared by the image's LEDs.

    Draws from ``rng`` only for the options that are on, so that images without them stay the same.
    """
    out = {}
    n = len(distance)
    if cfg.led_profile == "disc" and cfg.led_size > 0:
        out["disc_px"] = fx * cfg.led_size / np.asarray(distance, dtype=np.float64)
    if cfg.led_halo > 0:
        lo, hi = cfg.led_halo_px
        out.update(
            halo_fraction=cfg.led_halo, halo_px=rng.uniform(lo, hi) if hi > lo else lo, halo_beta=cfg.led_halo_beta
        )
    if cfg.defocus_px > 0:
        out["defocus_px"] = cfg.defocus_px
    lo, hi = cfg.motion_blur_px
    if hi > 0:
        out.update(motion_px=rng.uniform(lo, hi) if hi > lo else lo, motion_angle=rng.uniform(0.0, np.pi))
    return {k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).copy() for k, v in out.items()}


def _load_given_camera(path: str, which: str, cfg: SimConfig):
    option = f"calib_{which.lower()}"
    p = Path(path)
    if not p.is_file():
        raise SimOptionError(option, f"calibration file not found: {p}")
    cam = load_camera(p, name=which)  # CalibrationError names the file
    w, h = cfg.width, cfg.height
    if cam.size is None:
        if w is None or h is None:
            raise CalibrationError(p, "the file gives no image size; pass --resolution WxH too")
        cam = replace(cam, width=w, height=h)
    elif (w is not None and w != cam.width) or (h is not None and h != cam.height):
        raise SimOptionError(
            "width",
            f"--resolution {w}x{h} differs from the calibration's "
            f"{cam.width}x{cam.height} ({p}); drop --resolution or use a matching file",
        )
    return cam.with_name(which)


def _prepare_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise DatasetError(out, "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise DatasetError(out, "folder exists and is not empty; choose a new folder or pass --overwrite")
        if not any((out / n).exists() for n in _OUR_FILES):
            raise DatasetError(out, "refusing to overwrite a folder that does not hold a simulated dataset")
        for sub in ("a", "b"):
            if (out / sub).is_dir():
                shutil.rmtree(out / sub)
        for n in _OUR_FILES:
            if (out / n).exists():
                (out / n).unlink()
    out.mkdir(parents=True, exist_ok=True)
    (out / "a").mkdir()
    (out / "b").mkdir()


def _rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path, start)).as_posix()


def simulate_dataset(
    out: str | os.PathLike,
    cfg: SimConfig,
    *,
    calib_dir: str | os.PathLike | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """Simulate ``cfg.frames`` frame pairs into the folder ``out``.

    Args:
        out: the dataset folder (created; must be empty unless ``overwrite``).
        cfg: every option (:class:`~markercl.sim.scene.SimConfig`).
        calib_dir: where to write ``cam_a.yaml`` / ``cam_b.yaml`` (default
            ``out``); ``dataset.yaml`` refers to them by relative path.
        overwrite: replace a previous simulation in ``out``.
        progress: called as ``progress(done, total)`` after each frame.

    Raises:
        SimOptionError: options that admit no scene (also raised by ``SimConfig``).
        DatasetError, CalibrationError: unusable output folder or ``--calib`` file.
    """
    out = Path(out)
    calib_dir = Path(calib_dir) if calib_dir is not None else out
    # cameras first, so that a bad --calib fails before anything is written
    cam_rng = np.random.default_rng([cfg.seed, 1])
    cam_a = _load_given_camera(cfg.calib_a, "A", cfg) if cfg.calib_a else make_camera(cfg, "A", cam_rng)
    cam_rng_b = np.random.default_rng([cfg.seed, 1, 1])
    cam_b = _load_given_camera(cfg.calib_b, "B", cfg) if cfg.calib_b else make_camera(cfg, "B", cam_rng_b)
    scene = build_scene(cfg, cam_a, cam_b, np.random.default_rng([cfg.seed, 2]))
    _prepare_out(out, overwrite)
    calib_dir.mkdir(parents=True, exist_ok=True)
    cam_paths = (calib_dir / "cam_a.yaml", calib_dir / "cam_b.yaml")
    save_camera(cam_a, cam_paths[0], cfg.calib_format)
    save_camera(cam_b, cam_paths[1], cfg.calib_format)
    # render with exactly what a reader of the dataset gets back
    cam_a = load_camera(cam_paths[0], name="A")
    cam_b = load_camera(cam_paths[1], name="B")
    scene = replace(scene, rig_a=replace(scene.rig_a, camera=cam_a), rig_b=replace(scene.rig_b, camera=cam_b))
    hot = tuple(
        HotPixels.random(c.width, c.height, cfg.hot_pixels, np.random.default_rng([cfg.seed, 4, i]))
        if cfg.hot_pixels
        else None
        for i, c in enumerate(scene.cameras)
    )
    ext = image_extension(cfg.image_format, cfg.is_color)
    n = cfg.frames
    R_all = np.empty((n, 3, 3))
    t_all = np.empty((n, 3))
    n_vis = n_drop = n_out = 0
    with (
        open(out / "truth_centroids.csv", "w", newline="", encoding="utf-8") as fc,
        open(out / "timestamps_a.csv", "w", newline="", encoding="utf-8") as fa,
        open(out / "timestamps_b.csv", "w", newline="", encoding="utf-8") as fb,
    ):
        wc = csv.writer(fc, lineterminator="\n")
        wc.writerow(TRUTH_CENTROID_COLUMNS)
        wa = csv.writer(fa, lineterminator="\n")
        wb = csv.writer(fb, lineterminator="\n")
        wa.writerow(["frame", "timestamp"])
        wb.writerow(["frame", "timestamp"])
        for k in range(n):
            name = scene.frame_names[k]
            fr = render_frame(scene, k, hot)
            for folder, img, data in (("a", fr.image_a, fr.encoded[0]), ("b", fr.image_b, fr.encoded[1])):
                if data is not None:  # the JPEG as compressed, not compressed again
                    atomic_write_bytes(out / folder / f"{name}{ext}", data, fsync=False)
                else:
                    write_image(out / folder / f"{name}{ext}", img)
            R_all[k], t_all[k] = fr.R_ab, fr.t_ab
            wa.writerow([name, format_float(scene.frame_times[k], 17)])
            wb.writerow([name, format_float(scene.frame_times_b[k], 17)])
            for ci in range(2):
                for m in range(2):
                    u, v = fr.uv_px[ci, m]
                    wc.writerow(
                        [
                            name,
                            "AB"[ci],
                            "LR"[m],
                            format_float(u, 12),
                            format_float(v, 12),
                            int(fr.visible[ci, m]),
                            fr.reason[ci, m],
                            format_float(fr.peak[ci, m], 6),
                            format_float(fr.sigma_px[ci, m], 6),
                        ]
                    )
            n_vis += int(fr.visible.sum())
            n_drop += int(np.isin(fr.reason, ("dropped", "occluded")).sum())
            n_out += int(np.isin(fr.reason, ("outside", "behind", "facing_away")).sum())
            if progress is not None:
                progress(k + 1, n)
    write_poses_csv(
        out / "groundtruth.csv",
        PoseTable.from_arrays(list(scene.frame_names), R_all, t_all, timestamp=scene.frame_times),
    )
    mocap_rows, untracked = 0, (0, 0)
    if cfg.mocap:
        mrng = np.random.default_rng([cfg.seed, 6])
        mount_a, mount_b = random_mount(mrng), random_mount(mrng)
        n_rows = mocap_sample_count(scene.frame_times, cfg.mocap_rate, cfg.mocap_time_offset)
        counts = [0, 0]

        def chunks():
            for times, bodies in simulate_mocap(
                scene.trajectory,
                mount_a,
                mount_b,
                frame_times=scene.frame_times,
                rate=cfg.mocap_rate,
                noise_m=cfg.mocap_noise,
                noise_deg=cfg.mocap_noise_deg,
                dropout=cfg.mocap_dropout,
                time_offset=cfg.mocap_time_offset,
                seed=cfg.seed,
            ):
                for i, b in enumerate(bodies):
                    counts[i] += int(np.sum(~np.all(np.isfinite(b.position), axis=1)))
                yield times, bodies

        write_motive_csv_chunks(
            out / "mocap.csv",
            n_rows,
            chunks(),
            version=cfg.mocap_version,
            frame_rate=cfg.mocap_rate,
            length_units=cfg.mocap_units,
            take_name=f"markercl simulation seed {cfg.seed}",
        )
        truth = mocap_truth(
            scene.trajectory,
            mount_a,
            mount_b,
            time_offset=cfg.mocap_time_offset,
            rate=cfg.mocap_rate,
            a_moving=cfg.a_moving,
        )
        atomic_write_text(
            out / "mocap_truth.yaml",
            "# True fixed transforms of this simulation (markercl simulate); for evaluation tests.\n"
            + yaml.safe_dump(truth.to_dict(), sort_keys=False, default_flow_style=None, width=100),
        )
        mocap_rows, untracked = n_rows, tuple(counts)
    doc = _dataset_doc(out, scene, cam_paths, ext)
    atomic_write_text(
        out / "dataset.yaml",
        "# Simulated by markercl simulate; see docs/simulator.md\n"
        + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100),
    )
    written = [p for p in out.rglob("*") if p.is_file()]
    if calib_dir.resolve() != out.resolve():
        written += list(cam_paths)
    total = sum(p.stat().st_size for p in written)
    return SimulationResult(
        path=out,
        dataset_yaml=out / "dataset.yaml",
        frames=n,
        leds_visible=n_vis,
        leds_dropped=n_drop,
        leds_out_of_view=n_out,
        mocap_samples=mocap_rows,
        mocap_untracked=untracked,
        bytes_written=total,
    )


def _dataset_doc(out: Path, scene: Scene, cam_paths, ext: str) -> dict:
    cfg = scene.config

    def rig(r, cam_path, folder, body):
        node = {
            "camera": _rel(cam_path, out),
            "images": folder,
            "markers": {"L": [float(x) for x in r.L], "R": [float(x) for x in r.R]},
            "timestamps": f"timestamps_{folder}.csv",
        }
        if cfg.mocap:
            node["mocap_body"] = body
        return node

    doc = {
        "name": f"markercl simulation, seed {cfg.seed}",
        "description": (
            f"{cfg.frames} simulated frame pairs ({cfg.motion} motion, rig A "
            f"{'moving' if cfg.a_moving else 'static'}); rig A's images (a/) show rig B's LEDs and "
            f"vice versa. Truth: groundtruth.csv, truth_centroids.csv" + (", mocap_truth.yaml." if cfg.mocap else ".")
        ),
        "rigs": {
            "A": rig(scene.rig_a, cam_paths[0], "a", BODY_NAMES[0]),
            "B": rig(scene.rig_b, cam_paths[1], "b", BODY_NAMES[1]),
        },
        "groundtruth": "groundtruth.csv",
    }
    if cfg.mocap:
        doc["mocap"] = "mocap.csv"
    sim = {
        "generator": f"markercl {__version__}",
        "seed": cfg.seed,
        "truth_centroids": "truth_centroids.csv",
        "image_extension": ext,
        "frame_rate": cfg.frame_rate,
        "options": cfg.to_dict(),
    }
    if cfg.mocap:
        sim["mocap_truth"] = "mocap_truth.yaml"
    doc["simulation"] = sim
    return doc
