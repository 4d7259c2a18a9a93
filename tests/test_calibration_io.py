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


# ------------------------------------------------------------ files of other tools, by content
# Layouts checked against public examples: open_vins's config/*/kalibr_imucam_chain.yaml (Kalibr
# camchains with a "%YAML:1.0" first line), OpenCV's samples/cpp/stereo_calib.cpp (FileStorage
# "M1 D1 M2 D2", then "R T ..."), and the OpenCV camera calibration tutorial's output
# (samples/cpp/tutorial_code/calib3d/camera_calibration/out_camera_data.yml: image_Width,
# Camera_Matrix, Distortion_Coefficients, exponents written as e+002). Numbers here are made up.

OPEN_VINS_STYLE = """
    %YAML:1.0

    cam0:
      T_imu_cam: #rotation from camera to IMU R_CtoI, position of camera in IMU p_CinI
        - [0.0149, -0.9999, 0.0041, -0.0216]
        - [0.9996, 0.0150, 0.0257, -0.0647]
        - [-0.0258, 0.0038, 0.9997, 0.0098]
        - [0.0, 0.0, 0.0, 1.0]
      cam_overlaps: [1]
      camera_model: pinhole
      distortion_coeffs: [-0.2834, 0.0740, 0.00019, 1.76e-05]
      distortion_model: radtan
      intrinsics: [458.6, 457.3, 367.2, 248.4] #fu, fv, cu, cv
      resolution: [752, 480]
      rostopic: /cam0/image_raw
    cam1:
      T_imu_cam:
        - [0.0126, -0.9998, 0.0182, -0.0198]
        - [0.9996, 0.0130, 0.0252, 0.0454]
        - [-0.0254, 0.0179, 0.9995, 0.0079]
        - [0.0, 0.0, 0.0, 1.0]
      cam_overlaps: [0]
      camera_model: pinhole
      distortion_coeffs: [0.01, -0.002, 0.0003, -0.00004]
      distortion_model: equidistant
      intrinsics: [282.0, 280.7, 416.0, 396.7]
      resolution: [848, 800]
      rostopic: /cam1/image_raw
    """


def test_kalibr_camchain_with_the_yaml_directive(tmp_path):
    from markercl.io.calibration import read_calibration

    p = write(tmp_path, "kalibr_imucam_chain.yaml", OPEN_VINS_STYLE)
    c0 = load_camera(p)
    assert c0.name == "cam0" and c0.model == "radtan" and c0.size == (752, 480)
    np.testing.assert_allclose([c0.fx, c0.fy, c0.cx, c0.cy], [458.6, 457.3, 367.2, 248.4])
    np.testing.assert_allclose(c0.dist[:4], [-0.2834, 0.0740, 0.00019, 1.76e-05])
    c1 = load_camera(p, camera="cam1")
    assert c1.model == "fisheye" and c1.size == (848, 800) and c1.fx == 282.0
    assert load_camera(p, camera=1).fx == 282.0  # an index means camN
    f = read_calibration(p)
    assert f.format == "kalibr" and f.names() == ["cam0", "cam1"] and f.default == "cam0"


def test_kalibr_with_the_directive_that_opencv_cannot_parse_is_read_by_yaml(tmp_path):
    p = write(
        tmp_path,
        "camchain.yaml",
        """
        %YAML:1.0
        cam0:
          camera_model: pinhole
          intrinsics: [400.0, 401.0, 320.0, 240.0]
          distortion_model: radtan
          distortion_coeffs: [-0.1, 0.01, 0.0, 0.0]
          resolution: [640, 480]
          rostopic: |
            /cam0/image_raw
        """,
    )
    cam = load_camera(p)
    assert cam.fy == 401.0 and cam.size == (640, 480)


def test_a_multi_camera_file_with_an_unusable_camera_still_gives_the_others(tmp_path):
    from markercl.io.calibration import read_calibration

    text = OPEN_VINS_STYLE.replace(
        "camera_model: pinhole\n      distortion_coeffs: [0.01", "camera_model: omni\n      distortion_coeffs: [0.01"
    )
    p = write(tmp_path, "c.yaml", text)
    f = read_calibration(p)
    assert f.entries[0].camera is not None and f.entries[1].camera is None
    assert "cam1.camera_model" in str(f.entries[1].error)
    assert load_camera(p).fx == 458.6
    with pytest.raises(CalibrationError, match="omni"):
        load_camera(p, camera="cam1")


def _stereo_filestorage(path, K1, D1, K2, D2, extrinsics=True, size=None):
    """A stereo calibration as OpenCV's stereo_calib sample writes it, with cv2.FileStorage."""
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in (("M1", K1), ("D1", D1), ("M2", K2), ("D2", D2)):
        fs.write(k, np.asarray(v, dtype=np.float64))
    if extrinsics:
        fs.write("R", np.eye(3))
        fs.write("T", np.array([[-0.12], [0.0], [0.001]]))
        fs.write("E", np.zeros((3, 3)))
        fs.write("F", np.zeros((3, 3)))
    if size is not None:
        fs.write("image_width", size[0])
        fs.write("image_height", size[1])
    fs.release()
    return path


K1 = [[700.5, 0, 639.0], [0, 701.0, 359.5], [0, 0, 1]]
K2 = [[702.0, 0, 641.5], [0, 702.5, 361.0], [0, 0, 1]]
D1 = [[-0.3, 0.1, 0.001, -0.001, 0.0, 0.01, 0.02, 0.003]]  # the rational model stereo_calib fits
D2 = [[-0.28, 0.09, 0.0, 0.0, 0.0]]


@pytest.mark.parametrize("ext", ["yml", "xml"])
def test_opencv_stereo_calibration_output(tmp_path, ext):
    from markercl.io.calibration import read_calibration

    p = _stereo_filestorage(tmp_path / f"intrinsics.{ext}", K1, D1, K2, D2)
    f = read_calibration(p)
    assert f.format == "stereo" and f.names() == ["1", "2"] and f.default == "1"
    a, b = load_camera(p), load_camera(p, camera="2")
    np.testing.assert_allclose(a.K, K1)
    np.testing.assert_allclose(b.K, K2)
    assert a.dist.size == 8 and b.dist.size == 5 and a.size is None and b.size is None
    assert load_camera(p, camera="left").fx == a.fx and load_camera(p, camera="Right").fx == b.fx
    assert load_camera(p, camera=2).fx == b.fx
    with pytest.raises(CalibrationError, match="no camera '3'.*1, 2"):
        load_camera(p, camera=3)
    assert any("image size" in n for n in f.notes)


def test_stereo_calibration_written_by_a_python_script_with_its_size(tmp_path):
    p = write(
        tmp_path,
        "stereo.yaml",
        """
        K1: [[700.5, 0, 639.0], [0, 701.0, 359.5], [0, 0, 1]]
        D1: [-0.3, 0.1, 0.001, -0.001, 0.0]
        K2: [[702.0, 0, 641.5], [0, 702.5, 361.0], [0, 0, 1]]
        D2: [-0.28, 0.09, 0.0, 0.0, 0.0]
        R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        T: [-0.12, 0, 0]
        image_size: [1280, 720]
        """,
    )
    a = load_camera(p, camera="1")
    assert a.size == (1280, 720) and a.cy == 359.5
    assert load_camera(p, camera="2").size == (1280, 720)


TUTORIAL_YML = """
    %YAML:1.0
    calibration_Time: "08/19/11 20:44:38"
    nrOfFrames: 8
    image_Width: 640
    image_Height: 480
    board_Width: 9
    board_Height: 6
    square_Size: 50.
    FixAspectRatio: 1.
    # flags:  +fix_aspectRatio +fix_principal_point +zero_tangent_dist
    flagValue: 14
    Camera_Matrix: !!opencv-matrix
       rows: 3
       cols: 3
       dt: d
       data: [ 6.5123456789012345e+002, 0., 3.1950000000000000e+002, 0.,
           6.5123456789012345e+002, 2.3950000000000000e+002, 0., 0., 1. ]
    Distortion_Coefficients: !!opencv-matrix
       rows: 5
       cols: 1
       dt: d
       data: [ -4.1234567890123456e-001, 5.0123456789012345e-001, 0., 0.,
           -5.7123456789012345e-001 ]
    Avg_Reprojection_Error: 3.8441346462381665e-001
    """

TUTORIAL_XML = """
    <?xml version="1.0"?>
    <opencv_storage>
    <calibration_Time>"08/19/11 20:44:38"</calibration_Time>
    <image_Width>640</image_Width>
    <image_Height>480</image_Height>
    <Camera_Matrix type_id="opencv-matrix">
    <rows>3</rows>
    <cols>3</cols>
    <dt>d</dt>
    <data>
     6.5123456789012345e+002 0. 3.1950000000000000e+002 0.
     6.5123456789012345e+002 2.3950000000000000e+002 0. 0. 1.</data></Camera_Matrix>
    <Distortion_Coefficients type_id="opencv-matrix">
    <rows>5</rows>
    <cols>1</cols>
    <dt>d</dt>
    <data>
     -4.1234567890123456e-001 5.0123456789012345e-001 0. 0.
     -5.7123456789012345e-001</data></Distortion_Coefficients>
    </opencv_storage>
    """


@pytest.mark.parametrize("name,text", [("out_camera_data.yml", TUTORIAL_YML), ("out_camera_data.xml", TUTORIAL_XML)])
def test_opencv_tutorial_output_spellings(tmp_path, name, text):
    cam = load_camera(write(tmp_path, name, text))
    assert cam.size == (640, 480)  # image_Width / image_Height, not "size unknown"
    assert cam.fx == pytest.approx(651.23456789012345, rel=1e-15) and cam.cx == 319.5
    np.testing.assert_allclose(cam.dist, [-0.41234567890123456, 0.50123456789012345, 0, 0, -0.57123456789012345])


def test_a_single_camera_file_refuses_another_camera_name(tmp_path):
    p = write(tmp_path, "c.yml", TUTORIAL_YML)
    with pytest.raises(CalibrationError, match="holds one camera.*leave camera_name out"):
        load_camera(p, camera="cam1")
