"""The compiled rays of a few pixels (``markercl._camera_numba.rays_radtan``) against the Python code.

``Camera.rays_from_few_pixels`` (the LED choice's rays) must give the same rays bit for bit with
and without the compiled kernel: the same Newton steps from OpenCV's first guess, the same unit
rays, the same re-projection test and the same hand-over to ``rays_from_pixels`` where that test
fails. Checked on seeded pixels over the image (and beyond it) of radtan cameras without
distortion, with 5, 8 (rational) and 12 (thin prism) coefficients, and with distortion strong
enough that part of the image cannot be inverted.
"""

from __future__ import annotations

import numpy as np
import pytest

from markercl import _compiled, camera
from markercl.camera import Camera

pytest.importorskip("numba")

CAMERAS = {
    "pinhole": Camera(K=[[900.0, 0, 640], [0, 905.0, 360], [0, 0, 1]], dist=[], width=1280, height=720),
    "c905": Camera(
        K=[[1303.0, 0, 799.5], [0, 1303.0, 599.5], [0, 0, 1]], dist=[-0.05, 0.02, 0, 0, 0], width=1600, height=1200
    ),
    "rational": Camera(
        K=[[700.0, 0.4, 640], [0, 702.0, 360], [0, 0, 1]],
        dist=[-0.25, 0.05, 0.0005, 0.0002, 0.01, 0.02, 0.01, 0.002],
        width=1280,
        height=720,
    ),
    "prism": Camera(
        K=[[700.0, 0.4, 640], [0, 702.0, 360], [0, 0, 1]],
        dist=[-0.25, 0.05, 0.0005, 0.0002, 0.01, 0.02, 0.01, 0.002, 0.001, -0.0005, 0.0008, 0.0002],
        width=1280,
        height=720,
    ),
    "strong": Camera(
        K=[[400.0, 0, 640], [0, 400.0, 400], [0, 0, 1]], dist=[-0.45, 0.3, 0.001, -0.002, -0.1], width=1280, height=800
    ),
}


def _python(cam, uv):
    before = _compiled.set_compiled(False)
    try:
        return cam.rays_from_few_pixels(uv)
    finally:
        _compiled.set_compiled(before)


@pytest.mark.parametrize("name", list(CAMERAS))
def test_compiled_rays_are_the_python_ones_bit_for_bit(name, monkeypatch):
    cam = CAMERAS[name]
    assert camera._rays_kernel() is not None
    handed_over = []
    real = Camera.rays_from_pixels
    monkeypatch.setattr(Camera, "rays_from_pixels", lambda self, uv: handed_over.append(1) or real(self, uv))
    rng = np.random.default_rng(len(name))
    n_compiled = 0
    for k in range(300):
        m = int(rng.integers(1, 5))
        spread = 0.6 if k % 3 else 1.4  # mostly inside the image, a third reaching beyond it
        uv = np.column_stack([(0.5 + spread * (rng.random(m) - 0.5)) * s for s in (cam.width, cam.height)])
        if k % 50 == 0:
            uv[0, 0] = np.nan  # a missing pixel: handed over in both
        before = len(handed_over)
        ref = _python(cam, uv)
        n_ref = len(handed_over) - before
        got = cam.rays_from_few_pixels(uv)
        n_compiled += len(handed_over) - before - n_ref == 0
        assert got.shape == ref.shape
        assert np.array_equal(got, ref, equal_nan=True), (name, k, uv)
    assert n_compiled >= 30, n_compiled  # the compiled path really runs (not a hand-over every time)


def test_rays_of_a_region_and_of_one_pixel_keep_their_shape():
    cam = CAMERAS["c905"]
    assert cam.rays_from_few_pixels([800.0, 600.0]).shape == (3,)
    assert cam.rays_from_few_pixels(np.full((2, 2, 2), 700.0)).shape == (2, 2, 3)


def test_the_kernels_model_codes_are_cameras_ones():
    """Camera._kernel_model (the index in MODELS) is the code the compiled projection reads."""
    from markercl import _camera_numba
    from markercl.camera import MODELS

    assert (_camera_numba.RADTAN, _camera_numba.FISHEYE) == (MODELS.index("radtan"), MODELS.index("fisheye"))
    assert CAMERAS["c905"]._kernel_model == _camera_numba.RADTAN
    assert len(CAMERAS["c905"]._kernel_params) == _camera_numba.CAM
