"""Calibration files: the three formats, the real samples, round trips, clear errors."""

import textwrap

import numpy as np
import pytest

from markercl.camera import Camera
from markercl.errors import CalibrationError
from markercl.io.calibration import detect_format, load_camera, save_camera


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text).lstrip("\n"))
    return p


# ------------------------------------------------------------ real samples
def test_real_opencv_filestorage_sample(formats_dir):
    cam = load_camera(formats_dir / "opencv-filestorage-camera.yml")
    np.testing.assert_allclose(cam.K, [[628.158, 0, 324.099], [0, 628.156, 260.908], [0, 0, 1]])
    np.testing.assert_allclose(cam.dist, [0.0995485, -0.206384, 0.00754589, 0.00336531, 0])
    assert cam.model == "radtan" and cam.size is None


def test_real_ros_camera_info_sample(formats_dir):
    cam = load_camera(formats_dir / "ros-camera-info.yaml")
    np.testing.assert_allclose(cam.K, [[438.783367, 0, 305.593336], [0, 437.302876, 243.738352], [0, 0, 1]])
    np.testing.assert_allclose(cam.dist, [-0.361976, 0.110510, 0.001014, 0.000505, 0.0])
    assert cam.size == (640, 480) and cam.name == "test_camera"
    # its corners are invertible and round-trip
    uv = np.array([[-0.5, -0.5], [639.5, 479.5], [320, 240]])
    np.testing.assert_allclose(cam.pixels_from_rays(cam.rays_from_pixels(uv)), uv, atol=1e-6)


# ------------------------------------------------------------ variants
def test_opencv_capitalised_keys_and_1xN(tmp_path):
    p = write(
        tmp_path,
        "c.yml",
        """
        %YAML:1.0
        ---
        Camera_Matrix: !!opencv-matrix
           rows: 3
           cols: 3
           dt: d
           data: [ 500., 0., 320., 0., 501., 240., 0., 0., 1. ]
        Distortion_Coefficients: !!opencv-matrix
           rows: 1
           cols: 5
           dt: d
           data: [ -0.1, 0.01, 0., 0., 0. ]
        image_width: 640
        image_height: 480
        """,
    )
    cam = load_camera(p)
    assert cam.fy == 501 and cam.dist[0] == -0.1 and cam.size == (640, 480)


def test_ros_rational_and_equidistant(tmp_path):
    base = """
        image_width: 1280
        image_height: 720
        camera_name: cam
        camera_matrix: {rows: 3, cols: 3, data: [700, 0, 640, 0, 700, 360, 0, 0, 1]}
        distortion_model: %s
        distortion_coefficients: {rows: 1, cols: %d, data: %s}
        """
    p = write(
        tmp_path, "r.yaml", base % ("rational_polynomial", 8, "[-0.3, 0.1, 0.001, 0.001, 0.01, 0.02, 0.01, 0.002]")
    )
    cam = load_camera(p)
    assert cam.model == "radtan" and cam.dist.size == 8
    p = write(tmp_path, "e.yaml", base % ("equidistant", 4, "[0.05, -0.01, 0.002, -0.0005]"))
    cam = load_camera(p)
    assert cam.model == "fisheye"
    np.testing.assert_allclose(cam.dist, [0.05, -0.01, 0.002, -0.0005])


def test_kalibr_camchain_radtan_and_equidistant(tmp_path):
    p = write(
        tmp_path,
        "camchain.yaml",
        """
        cam0:
          camera_model: pinhole
          intrinsics: [461.6, 460.3, 366.2, 249.0]
          distortion_model: radtan
          distortion_coeffs: [-0.27, 0.07, 0.0002, 0.00002]
          resolution: [752, 480]
          rostopic: /cam0/image_raw
        cam1:
          T_cn_cnm1:
          - [1, 0, 0, -0.11]
          - [0, 1, 0, 0]
          - [0, 0, 1, 0]
          - [0, 0, 0, 1]
          camera_model: pinhole
          intrinsics: [280.0, 281.0, 320.0, 240.0]
          distortion_model: equidistant
          distortion_coeffs: [0.01, -0.002, 0.0003, -0.00004]
          resolution: [640, 480]
        """,
    )
    c0 = load_camera(p)
    assert c0.model == "radtan" and c0.size == (752, 480) and c0.fx == 461.6 and c0.cy == 249.0
    c1 = load_camera(p, camera="cam1")
    assert c1.model == "fisheye" and c1.fx == 280.0
    with pytest.raises(CalibrationError, match="cam7"):
        load_camera(p, camera="cam7")


@pytest.mark.parametrize("fmt", ["opencv", "ros", "kalibr"])
@pytest.mark.parametrize("model", ["radtan", "fisheye"])
def test_write_then_read_back(tmp_path, fmt, model):
    dist = [-0.2, 0.05, 0.001, -0.002] if model == "radtan" else [0.03, -0.01, 0.002, -0.0003]
    cam = Camera(
        K=[[812.25, 0, 801.5], [0, 811.75, 598.25], [0, 0, 1]],
        dist=dist,
        model=model,
        width=1600,
        height=1200,
        name="x",
    )
    back = load_camera(save_camera(cam, tmp_path / f"cam.{fmt}.yaml", fmt))
    assert detect_format((tmp_path / f"cam.{fmt}.yaml").read_text()) == fmt
    np.testing.assert_array_equal(back.K, cam.K)
    np.testing.assert_array_equal(back.dist[:4], cam.dist[:4])
    assert back.model == model and back.size == (1600, 1200)


# ------------------------------------------------------------ errors
@pytest.mark.parametrize(
    "text,key",
    [
        (
            "%YAML:1.0\ndistortion_coefficients: !!opencv-matrix\n"
            "   rows: 1\n   cols: 4\n   dt: d\n   data: [0,0,0,0]\n",
            "camera_matrix",
        ),
        (
            "%YAML:1.0\ncamera_matrix: !!opencv-matrix\n"
            "   rows: 3\n   cols: 3\n   dt: d\n   data: [1,0,0,0,1,0,0,0,1]\n",
            "distortion_coefficients",
        ),
        (
            "camera_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\ndistortion_model: plumb_bob\n",
            "distortion_coefficients",
        ),
        (
            "camera_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0]}\ndistortion_model: plumb_bob\n"
            "distortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}\n",
            "camera_matrix",
        ),
        (
            "camera_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\ndistortion_model: kannala8\n"
            "distortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}\n",
            "distortion_model",
        ),
        (
            "cam0:\n  camera_model: pinhole\n  distortion_model: radtan\n  distortion_coeffs: [0, 0, 0, 0]\n",
            "cam0.intrinsics",
        ),
        ("cam0:\n  camera_model: omni\n  intrinsics: [1, 1, 1, 1, 1]\n", "cam0.camera_model"),
        # FileStorage matrices whose rows x cols do not match their data (OpenCV asserts on these)
        (
            "%YAML:1.0\ncamera_matrix: !!opencv-matrix\n"
            "   rows: 2\n   cols: 3\n   dt: d\n   data: [1,0,0,0,1,0,0,0,1]\n"
            "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 4\n   dt: d\n   data: [0,0,0,0]\n",
            "camera_matrix",
        ),
        (
            "%YAML:1.0\ncamera_matrix: !!opencv-matrix\n"
            "   rows: 3\n   cols: 3\n   dt: d\n   data: [1,0,0,0,1,0,0,0,1]\n"
            "distortion_coefficients: !!opencv-matrix\n   rows: 4\n   cols: 1\n   dt: d\n   data: [0,0,0,0,0]\n",
            "distortion_coefficients",
        ),
    ],
)
def test_incomplete_files_name_file_and_key(tmp_path, text, key):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(CalibrationError) as ei:
        load_camera(p)
    msg = str(ei.value)
    assert str(p) in msg and key in msg


@pytest.mark.parametrize(
    "text,match",
    [
        ("just: [a, list\n", "not valid YAML"),
        ("- 1\n- 2\n", "not a mapping"),
        ("foo: 1\n", "not a known calibration format"),
        ("%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: [oops\n", "OpenCV cannot"),
    ],
)
def test_malformed_files(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(CalibrationError, match=match) as ei:
        load_camera(p)
    assert str(p) in str(ei.value)


def test_missing_file(tmp_path):
    with pytest.raises(CalibrationError, match="not found"):
        load_camera(tmp_path / "nope.yaml")
