"""The LED detection options shared by ``markercl detect`` and ``markercl solve``."""

from __future__ import annotations

import click

_CENTROIDS = ("windowed", "weighted", "binary", "contour")


def _range(text: str) -> tuple[float, float]:
    parts = [p for p in str(text).replace(":", ",").split(",") if p.strip()]
    if len(parts) != 2:
        raise click.BadParameter(f"expected MIN,MAX in metres, got {text!r}", param_hint="--distance-range")
    try:
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise click.BadParameter(f"expected numbers MIN,MAX, got {text!r}", param_hint="--distance-range") from None


def detector_options(f):
    """Add ``--threshold --centroid --identify --led-colors --roi --distance-range`` to a command."""
    opts = [
        click.option(
            "--threshold",
            type=float,
            default=None,
            help="Fixed detection threshold in grey levels. Default: automatic from the image histogram.",
        ),
        click.option(
            "--centroid",
            type=click.Choice(_CENTROIDS),
            default="windowed",
            show_default=True,
            help="Centroid estimator (docs/detection.md).",
        ),
        click.option(
            "--identify",
            "rules",
            default="upright",
            show_default=True,
            help="L/R rules in order: upright, temporal, color (comma-separated).",
        ),
        click.option(
            "--led-colors",
            default=None,
            help="LED colours for the color rule: L,R of both rigs (e.g. red,green) or A.L,A.R,B.L,B.R. "
            "Puts 'color' first among the --identify rules if it is not there.",
        ),
        click.option(
            "--roi/--no-roi",
            default=False,
            show_default=True,
            help="Search first near the previous frame's LEDs (falls back to the whole frame).",
        ),
        click.option(
            "--distance-range",
            default=None,
            metavar="MIN,MAX",
            help="Plausible camera-to-camera distances in metres: they bound the LEDs' image sizes and "
            "separations, and a choice implying a distance outside them is not ok. Default: the widest range "
            "the rigs allow (both LEDs in the image, at least 2 px apart).",
        ),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def detector_config(threshold, centroid, rules, led_colors, roi, distance_range):
    """The :class:`markercl.detect.DetectorConfig` of those options (a usage error if they conflict)."""
    from markercl.detect import DetectorConfig
    from markercl.detect.identify import parse_led_colors

    ident = tuple(r.strip() for r in rules.split(",") if r.strip())
    if led_colors is not None and "color" not in ident:
        ident = ("color",) + ident  # colours given: the user wants them used
    kw = dict(centroid=centroid, use_roi=roi, identify=ident)
    if threshold is not None:
        kw["threshold"] = threshold
    if led_colors is not None:
        try:
            kw["led_colors"] = parse_led_colors(led_colors)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--led-colors") from None
    if distance_range is not None:
        kw["distance_range_m"] = _range(distance_range)
    try:
        return DetectorConfig(**kw)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
