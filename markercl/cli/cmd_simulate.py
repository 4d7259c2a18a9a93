"""``markercl simulate``: write a simulated dataset (images, calibration, ground truth, mocap)."""

from __future__ import annotations

from pathlib import Path

import click

# SimConfig field -> the option that sets it (for error messages)
_OPTION_OF = {
    "width": "--resolution",
    "height": "--resolution",
    "fov_deg": "--fov",
    "led_blur_px": "--led-blur",
    "margin_px": "--margin",
    "a_moving": "--a-moving",
    "color": "--color",
    "mocap": "--mocap",
}


def _opt(field: str) -> str:
    return _OPTION_OF.get(field, "--" + field.replace("_", "-"))


# LEDs as real cameras show them (docs/simulator.md): option -> SimConfig field
_REAL_LED_FIELDS = {
    "led_profile": "led_profile",
    "led_halo": "led_halo",
    "led_halo_radius": "led_halo_px",
    "led_halo_beta": "led_halo_beta",
    "defocus": "defocus_px",
    "motion_blur": "motion_blur_px",
    "column_bloom": "column_bloom",
    "column_bloom_up": "column_bloom_up",
    "gamma": "gamma",
    "jpeg_quality": "jpeg_quality",
}
_OPTION_OF.update({v: "--" + k.replace("_", "-") for k, v in _REAL_LED_FIELDS.items()})


def _real_led_options(f):
    """The options of the real-LED image formation: emitter disc, halo, defocus, motion, blooming, tone, JPEG."""
    opts = [
        click.option(
            "--led-profile",
            type=click.Choice(["gaussian", "disc"]),
            default="gaussian",
            show_default=True,
            help="LED image: one Gaussian (blur and emitter size), or the emitter's disc (--led-size, a "
            "diffuser) blurred by --led-blur; bright discs clip into plateaus.",
        ),
        click.option(
            "--led-halo", type=float, default=0.0, show_default=True, help="Fraction of LED light in a faint halo."
        ),
        click.option(
            "--led-halo-radius",
            default="6",
            show_default=True,
            metavar="MIN,MAX",
            help="Halo core radius, px (Moffat profile; one draw per image).",
        ),
        click.option(
            "--led-halo-beta", type=float, default=2.0, show_default=True, help="Halo power (1 + r^2/r0^2)^-beta."
        ),
        click.option("--defocus", type=float, default=0.0, show_default=True, help="Defocus disc radius, px."),
        click.option(
            "--motion-blur",
            default="0",
            show_default=True,
            metavar="MIN,MAX",
            help="Motion streak length per image, px (random direction, constant brightness).",
        ),
        click.option(
            "--column-bloom",
            type=float,
            default=0.0,
            show_default=True,
            help="Fraction of the charge above full well that fills its column up to full well (CCD blooming).",
        ),
        click.option(
            "--column-bloom-up", type=float, default=0.5, show_default=True, help="The part of it flowing up."
        ),
        click.option(
            "--gamma", type=float, default=1.0, show_default=True, help="Tone curve x^(1/gamma) (2.2: a webcam's)."
        ),
        click.option(
            "--jpeg-quality",
            type=int,
            default=None,
            help="Write JPEG images of this quality (4:2:0 chroma for colour), as webcams and MJPEG recorders do.",
        ),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


@click.command("simulate")
@click.argument("out", type=click.Path(path_type=Path, file_okay=False))
@click.option("--frames", "-n", type=int, default=30, show_default=True, help="Frame pairs to simulate.")
@click.option("--seed", "-s", type=int, default=0, show_default=True, help="Random seed (same seed, same files).")
@click.option("--overwrite", is_flag=True, help="Replace a previous simulation in OUT.")
@click.option(
    "--calib-dir",
    type=click.Path(path_type=Path, file_okay=False),
    help="Write cam_a.yaml/cam_b.yaml here instead of OUT (dataset.yaml points to them).",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
@click.option(
    "--bag",
    is_flag=True,
    help="Also write the dataset as one ROS 2 bag, OUT/recording.mcap (mono8 images, camera_info, the mocap "
    "bodies as PoseStamped), with OUT/dataset_bag.yaml to solve it (docs/ros.md). Needs markercl[ros].",
)
# cameras
@click.option("--resolution", metavar="WxH", help="Image size of the generated cameras [1600x1200].")
@click.option("--fov", type=float, default=75.0, show_default=True, help="Diagonal field of view, degrees.")
@click.option(
    "--distortion",
    default="-0.08,0.02,0,0,0",
    show_default=True,
    metavar="K1,K2,P1,P2[,K3]",
    help="Radial-tangential coefficients of the generated cameras, or 'none'.",
)
@click.option(
    "--camera-spread",
    type=float,
    default=1.0,
    show_default=True,
    help="Scale of the random differences between the two cameras (0: identical).",
)
@click.option(
    "--calib",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Use this calibration file for both cameras (any supported format).",
)
@click.option("--calib-a", type=click.Path(path_type=Path, dir_okay=False), help="Calibration for A's camera.")
@click.option("--calib-b", type=click.Path(path_type=Path, dir_okay=False), help="Calibration for B's camera.")
@click.option(
    "--calib-format",
    type=click.Choice(["opencv", "ros", "kalibr"]),
    default="opencv",
    show_default=True,
    help="Format of the calibration files written.",
)
# rigs
@click.option("--baseline-a", type=float, default=0.831, show_default=True, help="Rig A's LED baseline, m.")
@click.option("--baseline-b", type=float, default=0.757, show_default=True, help="Rig B's LED baseline, m.")
@click.option(
    "--offset-a", type=float, default=0.0, show_default=True, help="Rig A's camera offset from its L-R line, m."
)
@click.option(
    "--offset-a-dir",
    type=float,
    default=0.0,
    show_default=True,
    help="Direction of that offset, degrees: 0 camera above the rod, 90 in front, 180 below.",
)
@click.option("--offset-b", type=float, default=0.0, show_default=True, help="Rig B's camera offset, m.")
@click.option("--offset-b-dir", type=float, default=0.0, show_default=True, help="Its direction, degrees.")
# poses and motion
@click.option(
    "--distance", default="3.5-6.5", show_default=True, metavar="MIN-MAX", help="Camera-to-camera distance range, m."
)
@click.option(
    "--height-a",
    default="0.9-1.2",
    show_default=True,
    metavar="MIN-MAX",
    help="Rig A's camera height above the floor, m.",
)
@click.option(
    "--height-b",
    default="1.0-2.0",
    show_default=True,
    metavar="MIN-MAX",
    help="Rig B's camera height above the floor, m.",
)
@click.option(
    "--yaw", default="-20,20", show_default=True, metavar="MIN,MAX", help="Rig B's yaw away from facing A, degrees."
)
@click.option("--pitch", default="-12,12", show_default=True, metavar="MIN,MAX", help="Rig B's pitch, degrees.")
@click.option(
    "--roll",
    default="-20,20",
    show_default=True,
    metavar="MIN,MAX",
    help="Rig B's roll about its line of sight to A, degrees.",
)
@click.option(
    "--margin",
    type=float,
    default=20.0,
    show_default=True,
    help="Keep every LED at least this many pixels inside both images.",
)
@click.option(
    "--motion",
    type=click.Choice(["static", "smooth"]),
    default="static",
    show_default=True,
    help="static: independent tripod poses (the paper); smooth: a continuous trajectory.",
)
@click.option("--fps", type=float, help="Camera frame rate, Hz [1 for static, 15 for smooth].")
@click.option(
    "--motion-period", type=float, default=2.0, show_default=True, help="smooth: seconds between random control poses."
)
@click.option("--a-moving/--a-static", default=False, show_default=True, help="Whether rig A moves too.")
@click.option(
    "--speed",
    type=float,
    default=None,
    help="smooth: mean speed of B relative to A, m/s (sets the period between control poses).",
)
@click.option(
    "--camera-offset-ms",
    type=float,
    default=0.0,
    show_default=True,
    help="Rig B's images this many ms after rig A's (unsynchronised cameras; timestamps files say so).",
)
@click.option(
    "--occlude",
    type=float,
    default=0.0,
    show_default=True,
    help="Fraction of the images in which one LED (L or R at random) is hidden.",
)
# image formation
@click.option(
    "--led-brightness",
    type=float,
    default=0.7,
    show_default=True,
    help="On-axis LED peak at 5 m, fraction of full scale (>1 saturates).",
)
@click.option("--led-blur", type=float, default=1.0, show_default=True, help="Blur sigma of an LED spot, px.")
@click.option("--led-size", type=float, default=0.003, show_default=True, help="LED emitter diameter, m.")
@click.option(
    "--led-viewing-angle",
    type=float,
    default=140.0,
    show_default=True,
    help="LED viewing angle (full angle at half intensity), degrees.",
)
@click.option(
    "--led-colors",
    default="white",
    show_default=True,
    metavar="COLORS",
    help="'white', 'distinct' (L red, R green), or 1, 2 (L,R) or 4 (A.L,A.R,B.L,B.R) comma-separated "
    "names (white red green blue yellow cyan magenta) or B/G/R triples.",
)
@click.option("--color/--grey", default=None, help="BGR or grey images [colour iff an LED is not white].")
@click.option("--bit-depth", type=click.Choice(["8", "16"]), default="8", show_default=True)
@click.option(
    "--image-format",
    type=click.Choice(["png", "pnm", "jpg"]),
    default="png",
    show_default=True,
    help="png, pnm (.pgm grey / .ppm colour), or jpg (--jpeg-quality, 90 by default).",
)
@click.option(
    "--background", type=float, default=0.01, show_default=True, help="Ambient light, fraction of full scale."
)
@click.option(
    "--read-noise",
    "--pixel-noise",
    "read_noise",
    type=float,
    default=1.5,
    show_default=True,
    help="Read noise std, 8-bit grey levels.",
)
@click.option(
    "--full-well",
    type=float,
    default=4000.0,
    show_default=True,
    help="Electrons at full scale (shot noise); 0 turns shot noise off.",
)
@click.option("--black-level", type=float, default=2.0, show_default=True, help="Black level, 8-bit grey levels.")
@click.option("--hot-pixels", type=int, default=0, show_default=True, help="Hot pixels per camera (fixed pattern).")
@click.option(
    "--bloom",
    type=float,
    default=0.0,
    show_default=True,
    help="Fraction of the charge above full well spilt along the column.",
)
@click.option(
    "--distractors", default="0", show_default=True, metavar="MIN-MAX", help="Distractor blobs per image, e.g. 1-3."
)
@click.option(
    "--distractor-kinds", default="reflection,lamp,blob", show_default=True, help="Kinds of distractors to draw from."
)
@click.option(
    "--drop-prob", type=float, default=0.0, show_default=True, help="Probability that an LED is missing from an image."
)
# motion capture
@click.option("--mocap/--no-mocap", default=True, show_default=True, help="Write the Motive CSV.")
@click.option("--mocap-rate", type=float, default=120.0, show_default=True, help="Mocap samples per second.")
@click.option("--mocap-noise", type=float, default=0.0002, show_default=True, help="Position noise std, m.")
@click.option("--mocap-noise-deg", type=float, default=0.05, show_default=True, help="Orientation noise std, deg.")
@click.option(
    "--mocap-dropout",
    type=float,
    default=0.002,
    show_default=True,
    help="Probability per sample that a tracking gap (blank rows) starts.",
)
@click.option(
    "--mocap-time-offset",
    type=float,
    default=0.0,
    show_default=True,
    help="Mocap clock minus camera clock, s: t_mocap = t_camera + offset (what markercl evaluate --time-offset takes).",
)
@click.option(
    "--mocap-version",
    type=click.Choice(["1.21", "1.23"]),
    default="1.23",
    show_default=True,
    help="Motive CSV format version.",
)
@click.option(
    "--mocap-units", type=click.Choice(["Meters", "Centimeters", "Millimeters"]), default="Meters", show_default=True
)
@_real_led_options
def command(
    out: Path,
    frames,
    seed,
    overwrite,
    calib_dir,
    quiet,
    bag,
    resolution,
    fov,
    distortion,
    camera_spread,
    calib,
    calib_a,
    calib_b,
    calib_format,
    baseline_a,
    baseline_b,
    offset_a,
    offset_a_dir,
    offset_b,
    offset_b_dir,
    distance,
    height_a,
    height_b,
    yaw,
    pitch,
    roll,
    margin,
    motion,
    fps,
    motion_period,
    a_moving,
    speed,
    camera_offset_ms,
    occlude,
    led_brightness,
    led_blur,
    led_size,
    led_viewing_angle,
    led_colors,
    color,
    bit_depth,
    image_format,
    background,
    read_noise,
    full_well,
    black_level,
    hot_pixels,
    bloom,
    distractors,
    distractor_kinds,
    drop_prob,
    mocap,
    mocap_rate,
    mocap_noise,
    mocap_noise_deg,
    mocap_dropout,
    mocap_time_offset,
    mocap_version,
    mocap_units,
    **real_leds,
):
    """Simulate a dataset into the folder OUT.

    Two rigs (camera + LEDs L and R) watch each other: rig A's images (OUT/a)
    show rig B's LEDs and vice versa. Writes dataset.yaml, calibrations,
    images, timestamps, groundtruth.csv (true pose of B in A per frame),
    truth_centroids.csv, mocap.csv (OptiTrack Motive) and mocap_truth.yaml.
    Defaults follow the experiments of Dugas et al. (Section 4).
    With --bag, also recording.mcap and dataset_bag.yaml (the same data as a ROS 2 bag).
    docs/simulator.md describes the model and every option.
    """
    from markercl.io.files import check_output_folder
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig, SimOptionError, parse_floats, parse_resolution

    check_output_folder(out, "OUT")  # before any rendering
    if bag:
        from markercl.ros import require_rosbags

        require_rosbags()  # before any rendering: a missing extra is one line
    if calib_dir is not None:
        check_output_folder(calib_dir, "--calib-dir")

    try:
        w = h = None
        if resolution is not None:
            w, h = parse_resolution(resolution, "width")
        if calib is not None and (calib_a is not None or calib_b is not None):
            raise SimOptionError("calib", "give either --calib (both cameras) or --calib-a/--calib-b")
        cfg = SimConfig(
            frames=frames,
            seed=seed,
            width=w,
            height=h,
            fov_deg=fov,
            distortion=parse_floats(distortion, "distortion"),
            camera_spread=camera_spread,
            calib_a=str(calib_a or calib) if (calib_a or calib) else None,
            calib_b=str(calib_b or calib) if (calib_b or calib) else None,
            calib_format=calib_format,
            baseline_a=baseline_a,
            baseline_b=baseline_b,
            offset_a=offset_a,
            offset_a_dir=offset_a_dir,
            offset_b=offset_b,
            offset_b_dir=offset_b_dir,
            distance=distance,
            height_a=height_a,
            height_b=height_b,
            yaw=yaw,
            pitch=pitch,
            roll=roll,
            margin_px=margin,
            motion=motion,
            fps=fps,
            motion_period=motion_period,
            a_moving=a_moving,
            speed=speed,
            camera_offset_ms=camera_offset_ms,
            occlude=occlude,
            led_brightness=led_brightness,
            led_blur_px=led_blur,
            led_size=led_size,
            led_viewing_angle=led_viewing_angle,
            led_colors=tuple(c.strip() for c in led_colors.split(",")),
            color=color,
            bit_depth=int(bit_depth),
            image_format=image_format,
            background=background,
            read_noise=read_noise,
            full_well=full_well,
            black_level=black_level,
            hot_pixels=hot_pixels,
            bloom=bloom,
            distractors=distractors,
            distractor_kinds=tuple(k.strip() for k in distractor_kinds.split(",") if k.strip()),
            drop_prob=drop_prob,
            mocap=mocap,
            mocap_rate=mocap_rate,
            mocap_noise=mocap_noise,
            mocap_noise_deg=mocap_noise_deg,
            mocap_dropout=mocap_dropout,
            mocap_time_offset=mocap_time_offset,
            mocap_version=mocap_version,
            mocap_units=mocap_units,
            **{_REAL_LED_FIELDS[k]: v for k, v in real_leds.items()},
        )
    except SimOptionError as exc:
        raise click.BadParameter(exc.problem, param_hint=f"'{_opt(exc.option)}'") from None

    def progress(done, total):
        if not quiet and (done == total or done % max(1, total // 10) == 0):
            click.echo(f"  {done}/{total} frame pairs", err=True)

    try:
        result = simulate_dataset(out, cfg, calib_dir=calib_dir, overwrite=overwrite, progress=progress)
    except SimOptionError as exc:
        opt = "--calib" if calib is not None and exc.option in ("calib_a", "calib_b") else _opt(exc.option)
        raise click.BadParameter(exc.problem, param_hint=f"'{opt}'") from None
    click.echo(result.summary())
    if bag:
        from markercl.sim.bag import write_simulation_bag

        def bag_progress(done, total):
            if not quiet and (done == total or done % max(1, total // 10) == 0):
                click.echo(f"  {done}/{total} frame pairs into the bag", err=True)

        written = write_simulation_bag(out, Path(out) / "recording.mcap", overwrite=overwrite, progress=bag_progress)
        click.echo(written.summary())
