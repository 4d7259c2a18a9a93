"""Frames: pairing modes, timestamps from files and names, image and video reading statuses."""

import cv2
import numpy as np
import pytest

from markercl.camera import Camera
from markercl.dataset import load_dataset
from markercl.errors import DatasetError
from markercl.frames import FrameReadError, VideoReader, pair_frames, read_image, read_timestamps, timestamp_from_stem
from markercl.io.calibration import save_camera

CAM = Camera(K=[[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]], dist=[], width=64, height=48)

HEAD = """
rigs:
  A: {camera: cam.yaml, images: %s, markers: {L: [-0.4, 0, 0], R: [0.4, 0, 0]}%s}
  B: {camera: cam.yaml, images: %s, markers: {L: [-0.3, 0, 0], R: [0.3, 0, 0]}%s}
"""


def make(tmp_path, stems_a, stems_b, ts_a=None, ts_b=None, pairing="", ext=".png"):
    save_camera(CAM, tmp_path / "cam.yaml")
    for name, stems in (("a", stems_a), ("b", stems_b)):
        (tmp_path / name).mkdir(exist_ok=True)
        for s in stems:
            cv2.imwrite(str(tmp_path / name / f"{s}{ext}"), np.zeros((48, 64), np.uint8))
    extra = {}
    for name, ts in (("a", ts_a), ("b", ts_b)):
        if ts is None:
            extra[name] = ""
            continue
        (tmp_path / f"t_{name}.csv").write_text("frame,timestamp\n" + "".join(f"{k},{v}\n" for k, v in ts.items()))
        extra[name] = f", timestamps: t_{name}.csv"
    (tmp_path / "dataset.yaml").write_text(HEAD % ("a", extra["a"], "b", extra["b"]) + pairing)
    return load_dataset(tmp_path)


def test_pair_by_timestamp_one_to_one_within_tolerance(tmp_path):
    ta = {"a0": 0.000, "a1": 0.100, "a2": 0.200, "a3": 0.300}
    tb = {"b0": 0.002, "b1": 0.098, "b2": 0.140, "b3": 0.299, "b4": 0.9}
    ds = make(tmp_path, ta, tb, ta, tb, "pairing: {by: timestamp, tolerance: 0.005}\n")
    rep = pair_frames(ds)
    got = {p.frame: (p.b.stem if p.b else None) for p in rep.pairs if p.a}
    assert got == {"a0": "b0", "a1": "b1", "a2": None, "a3": "b3"}
    assert sorted(rep.unmatched_b) == ["b2", "b4"] and rep.unmatched_a == ["a2"]
    skews = {p.frame: p.skew for p in rep.pairs if p.skew is not None}
    assert skews["a1"] == pytest.approx(-0.002) and skews["a3"] == pytest.approx(-0.001)
    assert rep.skew_stats()["max_abs_s"] == pytest.approx(0.002)
    # every frame of either camera is accounted for
    assert len(rep.pairs) == 4 + 2


def test_nearest_neighbour_is_resolved_one_to_one(tmp_path):
    # b0 is nearest to both a0 and a1: it goes to the closer one, a1 gets nothing within 3 ms
    ta, tb = {"a0": 0.0, "a1": 0.004}, {"b0": 0.003}
    ds = make(tmp_path, ta, tb, ta, tb, "pairing: {by: timestamp, tolerance: 0.0035}\n")
    got = {p.frame: (p.b.stem if p.b else None) for p in pair_frames(ds).pairs if p.a}
    assert got == {"a0": None, "a1": "b0"}


def test_timestamps_from_file_names(tmp_path):
    sa = ["cam_1702468800.100000", "cam_1702468800.200000"]
    sb = ["1702468800100000000", "1702468800200500000"]  # nanoseconds
    ds = make(tmp_path, sa, sb, pairing="pairing: {by: timestamp, tolerance: 0.001}\n")
    rep = pair_frames(ds)
    assert rep.n_complete == 2
    assert max(abs(p.skew) for p in rep.pairs) == pytest.approx(0.0005, abs=1e-6)


@pytest.mark.parametrize(
    "stem,unit,expected",
    [
        ("000123", "auto", 123.0),
        ("frame_12.5", "auto", 12.5),
        ("1702468800123", "auto", 1702468800.123),
        ("1702468800123456", "auto", 1702468800.123456),
        ("1702468800123456789", "auto", 1702468800.123456789),
        ("42", "ms", 0.042),
        ("nonumber", "auto", None),
    ],
)
def test_timestamp_from_stem(stem, unit, expected):
    t = timestamp_from_stem(stem, unit)
    assert (t is None) if expected is None else t == pytest.approx(expected, abs=1e-6)


def test_timestamp_pairing_without_any_timestamp_is_a_clear_error(tmp_path):
    ds = make(tmp_path, ["x"], ["y"], pairing="pairing: timestamp\n")
    with pytest.raises(DatasetError, match="no timestamp for frame 'x'"):
        pair_frames(ds)


def test_pair_by_index(tmp_path):
    ds = make(tmp_path, ["a1", "a2", "a10"], ["q1", "q2"], pairing="pairing: index\n")
    rep = pair_frames(ds)
    assert [(p.a.stem, p.b.stem if p.b else None) for p in rep.pairs] == [("a1", "q1"), ("a2", "q2"), ("a10", None)]


def test_timestamps_file_errors(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("frame,time\n1,2\n")
    with pytest.raises(DatasetError, match="header"):
        read_timestamps(p)
    p.write_text("frame,timestamp\n1,abc\n")
    with pytest.raises(DatasetError, match="line 2"):
        read_timestamps(p)
    p.write_text("frame,timestamp\n1,1.0\n1,2.0\n")
    with pytest.raises(DatasetError, match="twice"):
        read_timestamps(p)


# ---------------------------------------------------------------- reading
def test_read_image_statuses(tmp_path):
    good = tmp_path / "g.png"
    cv2.imwrite(str(good), np.full((48, 64), 7, np.uint8))
    assert read_image(good, (64, 48)).shape == (48, 64)
    with pytest.raises(FrameReadError) as e:
        read_image(tmp_path / "none.png")
    assert e.value.status == "missing_image"
    (tmp_path / "e.png").write_bytes(b"")
    with pytest.raises(FrameReadError) as e:
        read_image(tmp_path / "e.png")
    assert e.value.status == "empty_image"
    (tmp_path / "c.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 50)
    with pytest.raises(FrameReadError) as e:
        read_image(tmp_path / "c.png")
    assert e.value.status == "unreadable_image"
    # truncated JPEG/PNG
    data = good.read_bytes()
    (tmp_path / "t.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(FrameReadError) as e:
        read_image(tmp_path / "t.png")
    assert e.value.status == "unreadable_image"
    with pytest.raises(FrameReadError) as e:
        read_image(good, (640, 480))
    assert e.value.status == "wrong_image_size" and "640x480" in str(e.value)


@pytest.mark.parametrize(
    "ext,dtype,channels",
    [
        (".png", np.uint16, 1),
        (".tiff", np.uint16, 1),
        (".jpg", np.uint8, 3),
        (".png", np.uint8, 4),
        (".bmp", np.uint8, 3),
        (".tif", np.uint8, 1),
    ],
)
def test_read_depths_and_channels(tmp_path, ext, dtype, channels):
    shape = (48, 64) if channels == 1 else (48, 64, channels)
    img = (np.arange(np.prod(shape)) % (60000 if dtype == np.uint16 else 250)).astype(dtype).reshape(shape)
    p = tmp_path / f"x{ext}"
    assert cv2.imwrite(str(p), img)
    out = read_image(p, (64, 48))
    assert out.dtype == dtype and out.shape[:2] == (48, 64)
    assert out.ndim == (2 if channels == 1 else 3) and (out.ndim == 2 or out.shape[2] == 3)
    if ext in (".png", ".tiff", ".tif", ".bmp"):  # lossless
        np.testing.assert_array_equal(out, img if channels != 4 else img[:, :, :3])


def test_video_frames_and_times(tmp_path):
    p = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for i in range(6):
        w.write(np.full((48, 64, 3), i * 40, np.uint8))
    w.release()
    times = VideoReader.frame_times(p)
    np.testing.assert_allclose(times, np.arange(6) * 0.1, atol=1e-9)
    r = VideoReader(p)
    assert abs(int(r.read(2).mean()) - 80) <= 3 and abs(int(r.read(5).mean()) - 200) <= 3
    with pytest.raises(FrameReadError):
        r.read(9)
    r.close()


def test_image_missing_from_its_timestamps_file_is_an_error_not_a_guess(tmp_path):
    """With a timestamps file, an image without a line there must not fall back to the number in its
    file name (another clock): that paired cam_b_0005 with A's frame at t = 5 s."""
    ta = {f"{k:06d}": 1.0 + k for k in range(8)}
    tb = {f"cam_b_{k:04d}": 1.0 + k + 0.001 for k in range(8)}
    del tb["cam_b_0005"]
    ds = make(
        tmp_path, list(ta), [f"cam_b_{k:04d}" for k in range(8)], ta, tb, "pairing: {by: timestamp, tolerance: 0.005}\n"
    )
    with pytest.raises(DatasetError) as ei:
        pair_frames(ds)
    msg = str(ei.value)
    assert "t_b.csv" in msg and "cam_b_0005" in msg


def _noise_video(path, n=20):
    rng = np.random.default_rng(0)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (64, 48), isColor=False)
    for _ in range(n):
        w.write((rng.random((48, 64)) * 255).astype(np.uint8))
    w.release()


def test_damaged_video_is_reported_with_its_pairing(tmp_path):
    """A decoder drops damaged frames and renumbers the rest: index pairing would then shift silently."""
    save_camera(CAM, tmp_path / "cam.yaml")
    _noise_video(tmp_path / "a.avi")
    _noise_video(tmp_path / "b.avi")
    (tmp_path / "dataset.yaml").write_text(HEAD % ("a.avi", "", "b.avi", "") + "pairing: index\n")
    ds = load_dataset(tmp_path)
    assert pair_frames(ds).warnings == []
    d = bytearray((tmp_path / "a.avi").read_bytes())
    rng = np.random.default_rng(1)
    k = int(0.4 * len(d))
    d[k : k + 3000] = rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()
    (tmp_path / "a.avi").write_bytes(bytes(d))
    rep = pair_frames(ds)
    assert (
        VideoReader.announced_frames(tmp_path / "a.avi") == 20 and len(VideoReader.frame_times(tmp_path / "a.avi")) < 20
    )
    assert len(rep.warnings) == 1 and "a.avi" in rep.warnings[0] and "announces 20 frames" in rep.warnings[0]
    assert "WARNING" in rep.summary()


def test_grey_stored_as_three_equal_channels_is_read_as_grey(tmp_path):
    """A grey picture saved as BGR (BMP, JPEG, PPM, decoded video) must not look like a colour image:
    detection would count its three copies of the same noise as independent."""
    rng = np.random.default_rng(2)
    for dtype, scale in ((np.uint8, 255), (np.uint16, 65535), (np.float32, 1.0)):
        g = (rng.random((48, 64)) * scale).astype(dtype)
        img = np.dstack([g, g, g])
        out = check_image_for_test(img)
        assert out.ndim == 2 and out.dtype == dtype and np.array_equal(out, g)
        col = img.copy()
        col[31, 10, 2] = col[31, 10, 2] + (1 if dtype != np.float32 else 0.01)  # one pixel off, in an unsampled row
        assert check_image_for_test(col).ndim == 3
    p = tmp_path / "grey.bmp"
    cv2.imwrite(str(p), np.dstack([g.astype(np.uint8)] * 3))
    assert read_image(p).ndim == 2


def check_image_for_test(img):
    from markercl.frames import check_image

    return check_image(img, "test", None)
