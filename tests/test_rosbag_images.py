"""ROS bags in (markercl.ros): opening every bag form, images of every encoding, streaming and
resuming, damaged bags. Bags are written with rosbags' own writers from simulator images."""

from __future__ import annotations

import pickle
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

import cv2  # noqa: E402

from markercl.frames import read_image  # noqa: E402
from markercl.ros import (  # noqa: E402
    BagError,
    BagWriter,
    ImageStream,
    RosbagsMissing,
    bag_format,
    bag_topics,
    decode_image,
    format_topics,
    iter_images,
    require_rosbags,
)
from markercl.sim.bag import image_message  # noqa: E402

FORMATS = (".bag", ".db3", ".mcap")
T0 = 1_712_345_678_000_000_000  # an epoch stamp, so ns precision matters


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    from markercl.sim.dataset import simulate_dataset
    from markercl.sim.scene import SimConfig

    out = tmp_path_factory.mktemp("rosbag_sim") / "sim"
    simulate_dataset(out, SimConfig(frames=6, seed=11, width=320, height=240, mocap=False, distractors=(1, 2)))
    return out


@pytest.fixture(scope="module")
def grey(sim) -> np.ndarray:
    return cv2.imread(str(sim / "a" / "000000.png"), cv2.IMREAD_UNCHANGED)


def _colour(g: np.ndarray) -> np.ndarray:
    """A BGR image with three different channels, from a simulator image."""
    return np.ascontiguousarray(np.stack([g, 255 - g, np.roll(g, 7, axis=1)], axis=-1))


def _raw(bw, t_ns, enc, w, h, rows: np.ndarray, pad: int = 0, big: bool = False):
    """An Image message of byte rows ``(h, w * bpp)`` with ``pad`` garbage bytes per row."""
    rows = np.ascontiguousarray(rows).reshape(h, -1).view(np.uint8) if h else np.zeros((0, 0), np.uint8)
    if pad:
        junk = np.random.default_rng(1).integers(0, 256, (h, pad), dtype=np.uint8)
        rows = np.hstack([rows, junk])
    return bw.msg(
        "sensor_msgs/msg/Image",
        header=bw.header(t_ns, "cam"),
        height=h,
        width=w,
        encoding=enc,
        is_bigendian=int(big),
        step=rows.shape[1],
        data=rows.reshape(-1),
    )


def _compressed(bw, t_ns, fmt: str, data: bytes):
    return bw.msg(
        "sensor_msgs/msg/CompressedImage",
        header=bw.header(t_ns, "cam"),
        format=fmt,
        data=np.frombuffer(data, dtype=np.uint8),
    )


def _mosaic(bgr: np.ndarray, pattern: str) -> np.ndarray:
    """A Bayer mosaic of a BGR image: ``pattern`` gives the colours of the 2x2 cell, row-major."""
    idx = {"R": 2, "G": 1, "B": 0}
    out = np.empty(bgr.shape[:2], dtype=bgr.dtype)
    for k, c in enumerate(pattern):
        i, j = divmod(k, 2)
        out[i::2, j::2] = bgr[i::2, j::2, idx[c]]
    return out


def encoding_cases(g: np.ndarray, tmp: Path):
    """(name, message builder, expected array or a check function) for every encoding."""
    h, w = g.shape
    bgr = _colour(g)
    g16 = (g.astype(np.uint16) * 257 + np.arange(w, dtype=np.uint16)[None, :]).astype(np.uint16)
    alpha = np.full((h, w, 1), 77, np.uint8)
    png = cv2.imencode(".png", g)[1].tobytes()
    png16 = cv2.imencode(".png", g16)[1].tobytes()
    png_bgr = cv2.imencode(".png", bgr)[1].tobytes()
    jpg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
    (tmp / "ref.jpg").write_bytes(jpg)
    jpg_ref = read_image(tmp / "ref.jpg")  # what reading the same JPEG as a file gives
    cases = [
        ("mono8", lambda bw, t: _raw(bw, t, "mono8", w, h, g), g),
        ("mono8 padded", lambda bw, t: _raw(bw, t, "mono8", w, h, g, pad=13), g),
        ("8UC1", lambda bw, t: _raw(bw, t, "8UC1", w, h, g, pad=3), g),
        ("mono16 little", lambda bw, t: _raw(bw, t, "mono16", w, h, g16.astype("<u2"), pad=6), g16),
        ("mono16 big", lambda bw, t: _raw(bw, t, "mono16", w, h, g16.astype(">u2"), pad=2, big=True), g16),
        ("16UC1 big", lambda bw, t: _raw(bw, t, "16UC1", w, h, g16.astype(">u2"), big=True), g16),
        ("bgr8", lambda bw, t: _raw(bw, t, "bgr8", w, h, bgr, pad=5), bgr),
        ("rgb8", lambda bw, t: _raw(bw, t, "rgb8", w, h, bgr[..., ::-1]), bgr),
        ("bgra8", lambda bw, t: _raw(bw, t, "bgra8", w, h, np.concatenate([bgr, alpha], -1)), bgr),
        ("rgba8", lambda bw, t: _raw(bw, t, "rgba8", w, h, np.concatenate([bgr[..., ::-1], alpha], -1), pad=4), bgr),
        ("png", lambda bw, t: _compressed(bw, t, "png", png), g),
        ("png mono16", lambda bw, t: _compressed(bw, t, "mono16; png compressed mono16", png16), g16),
        ("png bgr8", lambda bw, t: _compressed(bw, t, "bgr8; png compressed bgr8", png_bgr), bgr),
        ("jpeg", lambda bw, t: _compressed(bw, t, "rgb8; jpeg compressed bgr8", jpg), jpg_ref),
        ("jpeg plain", lambda bw, t: _compressed(bw, t, "jpeg", jpg), jpg_ref),
    ]
    for pat in ("RGGB", "BGGR", "GBRG", "GRBG"):
        mos = _mosaic(bgr, pat)
        enc = f"bayer_{pat.lower()}8"
        code = getattr(cv2, f"COLOR_Bayer{pat}2BGR")
        cases.append((enc, lambda bw, t, e=enc, m=mos: _raw(bw, t, e, w, h, m, pad=2), cv2.cvtColor(mos, code)))
    return cases


def _write_cases(path: Path, cases) -> dict[int, tuple]:
    by_stamp = {}
    with BagWriter(path) as bw:
        for k, (name, build, expected) in enumerate(cases):
            t = T0 + k * 33_333_333
            bw.write(
                "/cam/image" if "png" not in name and "jpeg" not in name else "/cam/image/compressed", t, build(bw, t)
            )
            by_stamp[t] = (name, expected)
    return by_stamp


@pytest.mark.parametrize("ext", FORMATS)
def test_every_encoding_decodes_to_the_source_pixels(tmp_path, grey, ext):
    """Raw encodings and PNG bit for bit; JPEG as reading the same JPEG file gives; Bayer as
    OpenCV's demosaicing of the mosaic; in ROS 1, ROS 2 sqlite3 and ROS 2 MCAP bags."""
    cases = encoding_cases(grey, tmp_path)
    bag = tmp_path / f"enc{ext}"
    expected = _write_cases(bag, cases)
    seen = set()
    for topic in ("/cam/image", "/cam/image/compressed"):
        for fr in iter_images(bag, topic):
            name, want = expected[fr.stamp_ns]
            assert fr.status == "ok", (name, fr.message)
            assert fr.image.dtype == want.dtype and fr.image.shape == want.shape, name
            assert np.array_equal(fr.image, want), name
            assert fr.name == str(fr.stamp_ns) and abs(fr.timestamp - fr.stamp_ns * 1e-9) < 1e-9
            seen.add(name)
    assert seen == {c[0] for c in cases}


@pytest.mark.parametrize("pattern", ["RGGB", "BGGR", "GBRG", "GRBG"])
def test_bayer_patterns_give_the_right_colours(pattern):
    """A flat colour mosaicked with each ROS pattern comes back as that colour (BGR order)."""
    from markercl.ros import ImageMessage

    bgr = np.empty((16, 20, 3), np.uint8)
    bgr[:] = (30, 100, 200)
    mos = _mosaic(bgr, pattern)
    msg = ImageMessage(1, 1, "/c", False, f"bayer_{pattern.lower()}8", 20, 16, 20, data=mos.reshape(-1))
    out = decode_image(msg)
    assert out.shape == (16, 20, 3)
    assert np.array_equal(out[4:-4, 4:-4], np.broadcast_to(np.array([30, 100, 200], np.uint8), out[4:-4, 4:-4].shape))
    grey = decode_image(msg, bayer="grey")
    assert grey.shape == (16, 20) and abs(int(grey[8, 10]) - int(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)[8, 10])) <= 1


def test_yuv422_decodes_to_bgr():
    from markercl.ros import ImageMessage

    y = np.tile(np.linspace(20, 230, 16).astype(np.uint8), (4, 1))
    uyvy = np.empty((4, 16, 2), np.uint8)
    uyvy[..., 1] = y
    uyvy[..., 0] = 128  # U, V neutral: a grey picture
    out = decode_image(ImageMessage(1, 1, "/c", False, "yuv422", 16, 4, 32, data=uyvy.reshape(-1)))
    assert out.shape == (4, 16, 3)
    assert np.all(np.abs(out[..., 0].astype(int) - out[..., 2]) <= 1)
    assert np.all(np.diff(out[0, :, 1].astype(int)) > 0)


def test_odd_and_broken_messages_are_frame_statuses_and_the_stream_goes_on(tmp_path, grey):
    h, w = grey.shape
    bag = tmp_path / "odd.mcap"
    with BagWriter(bag) as bw:
        bw.write("/c", T0, _raw(bw, T0, "mono8", w, h, grey))
        bw.write("/c", T0 + 1, _raw(bw, T0 + 1, "32FC1", w // 4, h, grey))
        short = _raw(bw, T0 + 2, "mono8", w, h, grey)
        short.data = short.data[: w * (h - 1)]  # one row missing
        bw.write("/c", T0 + 2, short)
        bw.write("/c", T0 + 3, _raw(bw, T0 + 3, "mono8", 0, 0, np.zeros((0, 0), np.uint8)))
        bw.write("/c", T0 + 4, _raw(bw, T0 + 4, "bgr8", w // 3, h, grey[:, : (w // 3) * 3]))
        bw.write("/c/compressed", T0 + 5, _compressed(bw, T0 + 5, "jpeg", b"\xff\xd8 not a jpeg"))
        bw.write("/c/compressed", T0 + 6, _compressed(bw, T0 + 6, "16UC1; compressedDepth png", b"\x00" * 20))
        bw.write("/c/compressed", T0 + 7, _compressed(bw, T0 + 7, "h264", b"\x00" * 20))
        bw.write("/c", T0 + 8, _raw(bw, T0 + 8, "mono8", w, h, grey))
    got = [(f.stamp_ns - T0, f.status) for f in iter_images(bag, "/c")]
    assert got == [
        (0, "ok"),
        (1, "unsupported_encoding"),
        (2, "unreadable_image"),
        (3, "empty_image"),
        (4, "ok"),
        (8, "ok"),
    ]
    frames = list(iter_images(bag, "/c"))
    assert "32FC1" in frames[1].message and "supported" in frames[1].message and str(bag) in frames[1].message
    assert "truncated" in frames[2].message
    comp = [(f.stamp_ns - T0, f.status) for f in iter_images(bag, "/c/compressed")]
    assert comp == [(5, "unreadable_image"), (6, "unsupported_encoding"), (7, "unsupported_encoding")]


def _stamped_bag(path: Path, g: np.ndarray, n: int = 12, topics=("/a/image", "/b/image"), jitter: bool = False):
    """n frames per topic; with ``jitter`` the receive order differs from the stamp order."""
    rng = np.random.default_rng(5)
    stamps = {}
    with BagWriter(path) as bw:
        msgs = []
        for k in range(n):
            for i, topic in enumerate(topics):
                t = T0 + k * 50_000_000 + i * 1_000
                img = np.roll(g, k * 3 + i, axis=1)
                log = t + (int(rng.integers(0, 180_000_000)) if jitter else 2_000_000)
                msgs.append((log, topic, t, img))
                stamps[(topic, t)] = img
        for log, topic, t, img in sorted(msgs, key=lambda m: m[0]):
            bw.write(topic, log, image_message(bw, img, t, "cam"))
    return stamps


@pytest.mark.parametrize("ext", FORMATS)
def test_index_stream_resume_and_ordered_reading(tmp_path, grey, ext):
    bag = tmp_path / f"s{ext}"
    src = _stamped_bag(bag, grey, jitter=True)
    st = ImageStream(bag, ["/a/image", "/b/image"])
    ix = st.index()
    for topic in ("/a/image", "/b/image"):
        assert sorted(ix[topic].stamp_ns.tolist()) == sorted(t for tp, t in src if tp == topic)
        assert ix[topic].width == grey.shape[1] and ix[topic].encoding == "mono8" and not ix[topic].error
        assert np.all(ix[topic].log_ns >= ix[topic].stamp_ns)
    # the pairs of a run in stamp order, A then B, some done already (resume)
    wanted = sorted(src, key=lambda k: (k[1], k[0]))[6:]
    got = list(st.read(wanted, max_buffered=3))  # a small buffer: messages are dropped and fetched again
    assert [k for k, _ in got] == wanted
    for key, msg in got:
        assert np.array_equal(decode_image(msg), src[key])
    # resuming by receive time reads only from there
    cut = int(np.sort(ix["/a/image"].log_ns)[7])
    later = list(st.messages(start_log_ns=cut))
    assert all(m.log_ns >= cut for m in later) and len(later) == sum(
        int(np.sum(ix[t].log_ns >= cut)) for t in ("/a/image", "/b/image")
    )
    # skipping by stamp (no decoding of the skipped ones)
    t7 = int(np.sort(ix["/a/image"].stamp_ns)[7])
    assert {m.stamp_ns for m in st.messages(start_stamp_ns=t7)} == {t for _, t in src if t >= t7}


def test_messages_decode_in_worker_processes(tmp_path, grey):
    from concurrent.futures import ProcessPoolExecutor

    bag = tmp_path / "w.mcap"
    src = _stamped_bag(bag, grey, n=3)
    msgs = list(ImageStream(bag, ["/a/image", "/b/image"]).messages())
    assert pickle.loads(pickle.dumps(msgs[0])).stamp_ns == msgs[0].stamp_ns
    with ProcessPoolExecutor(max_workers=1) as ex:
        imgs = list(ex.map(decode_image, msgs))
    for m, img in zip(msgs, imgs):
        assert np.array_equal(img, src[(m.topic, m.stamp_ns)])


def test_bag_forms_folder_single_files_and_humble_db3_without_definitions(tmp_path, grey):
    folder = tmp_path / "rec"  # a ROS 2 bag folder with metadata.yaml
    _stamped_bag(folder, grey, n=2)
    assert bag_format(folder) == "ros2-dir" and (folder / "metadata.yaml").is_file()
    storage = next(folder.glob("*.mcap"))
    assert bag_format(storage) == "mcap"
    assert len(list(iter_images(storage, "/a/image"))) == 2
    (folder / "metadata.yaml").unlink()  # a killed recorder: the folder's one file is read, with a note
    st = ImageStream(folder, ["/a/image"])
    assert len(st.index()["/a/image"]) == 2 and any("metadata.yaml" in n for n in st.notes)
    # a .db3 as Humble writes it: no message definitions in the file (rosbags then uses Humble's types)
    db3 = tmp_path / "h.db3"
    src = _stamped_bag(db3, grey, n=2)
    with sqlite3.connect(db3) as con:
        con.execute("DELETE FROM message_definitions")
    frames = list(iter_images(db3, "/b/image"))
    assert [f.status for f in frames] == ["ok", "ok"]
    assert np.array_equal(frames[1].image, src[("/b/image", frames[1].stamp_ns)])
    for bad, why in ((tmp_path / "x.txt", "not a ROS bag"), (tmp_path / "nope.bag", "not found")):
        if why != "not found":
            bad.write_text("hello")
        with pytest.raises(BagError, match=why):
            bag_format(bad)


def test_unknown_topic_lists_the_topics_with_types_and_counts(tmp_path, grey):
    bag = tmp_path / "t.bag"
    _stamped_bag(bag, grey, n=3)
    with pytest.raises(BagError) as e:
        ImageStream(bag, ["/a/image_raw"])
    msg = str(e.value)
    assert str(bag) in msg and "/a/image_raw" in msg
    assert "/a/image (sensor_msgs/msg/Image, 3 messages)" in msg and "/b/image" in msg


@pytest.mark.parametrize("ext", FORMATS)
def test_topics_summary_for_info(tmp_path, grey, ext):
    bag = tmp_path / f"i{ext}"
    _stamped_bag(bag, grey, n=5)
    s = bag_topics(bag)
    assert s.message_count == 10 and [t.name for t in s.topics] == ["/a/image", "/b/image"]
    a = s.topics[0]
    assert a.count == 5 and a.msgtype == "sensor_msgs/msg/Image"
    assert a.span_s == pytest.approx(0.2, abs=1e-9) and a.rate_hz == pytest.approx(20.0)
    text = format_topics(s)
    assert "/a/image" in text and "20.00 Hz" in text and "0.200 s" in text and str(bag) in text


def _big_bag(path: Path, g: np.ndarray, n: int = 24) -> None:
    """Images large enough that the bag has many chunks (rosbags closes a chunk at 1 MB)."""
    big = np.tile(g, (3, 3))  # 960 x 720
    with BagWriter(path) as bw:
        for k in range(n):
            t = T0 + k * 100_000_000
            bw.write("/a/image", t, image_message(bw, np.roll(big, k, axis=0), t))


def _read_until_error(bag: Path) -> tuple[list[int], str]:
    good = []
    with pytest.raises(BagError) as e:
        for fr in iter_images(bag, "/a/image"):
            assert fr.status == "ok"
            good.append(fr.stamp_ns)
    return good, str(e.value)


def test_mcap_cut_short_reads_what_it_can_then_names_the_bag_and_the_last_good_time(tmp_path, grey):
    """A recorder that died before writing the summary and footer, or an incomplete copy."""
    bag = tmp_path / "full.mcap"
    _big_bag(bag, grey)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bag.read_bytes()[: int(bag.stat().st_size * 0.6)])
    ix = ImageStream(cut, ["/a/image"]).index()["/a/image"]
    assert 0 < len(ix) < 24 and str(cut) in ix.error and "cut short" in ix.error
    good, msg = _read_until_error(cut)
    assert good == sorted(ix.stamp_ns.tolist())
    assert str(cut) in msg and "cut short" in msg and "last good message received at" in msg
    assert f"{good[-1] // 10**9}.{good[-1] % 10**9:09d} s" in msg
    full = [f.stamp_ns for f in iter_images(bag, "/a/image")]
    assert good == full[: len(good)]
    # cut inside the first chunk: nothing is left, and the error says so
    cut.write_bytes(bag.read_bytes()[:5000])
    with pytest.raises(BagError, match="cut short.*nothing to read"):
        ImageStream(cut, ["/a/image"])


def _chunk_data_offset(bag: Path, k: int) -> int:
    """Where the data of chunk ``k`` starts (from rosbags' own readers of the index)."""
    if bag.suffix == ".bag":
        from rosbags.rosbag1 import Reader

        with Reader(bag) as r:
            return r.chunk_infos[k].pos + 300  # inside the chunk's (compressed) data
    from rosbags.rosbag2.storage_mcap import McapReader

    r = McapReader(bag)
    r.open()
    ch = r.chunks[k]
    r.close()
    return ch.chunk_start_offset + 9 + 28 + 4 + len(ch.compression) + 8  # record head, times, sizes, crc, name


@pytest.mark.parametrize("ext", [".mcap", ".db3", ".bag"])
def test_damage_mid_bag_is_an_error_after_the_good_frames(tmp_path, grey, ext):
    """Compressed chunks that no longer decompress (ROS 1 lz4, MCAP zstd), a sqlite page of garbage."""
    bag = tmp_path / f"d{ext}"
    if ext == ".db3":
        _big_bag(bag, grey)
        off = bag.stat().st_size // 2
    else:
        big = np.tile(grey, (3, 3))
        with BagWriter(bag, compress=True) as bw:
            for k in range(24):
                t = T0 + k * 100_000_000
                bw.write("/a/image", t, image_message(bw, np.roll(big, k, axis=0), t))
        off = _chunk_data_offset(bag, 3)
    data = bytearray(bag.read_bytes())
    data[off : off + 4096] = b"\xff" * 4096
    bag.write_bytes(bytes(data))
    ix = ImageStream(bag, ["/a/image"]).index()["/a/image"]
    good, msg = _read_until_error(bag)
    assert 0 < len(good) < 24 and good == sorted(ix.stamp_ns.tolist())
    assert str(bag) in msg and "damaged" in msg and "last good message" in msg and ix.error == msg


def test_a_record_skipped_without_an_error_is_still_reported(tmp_path, grey):
    """rosbags skips a message record whose header is garbage; the index pass compares with the index."""
    bag = tmp_path / "r.mcap"
    _big_bag(bag, grey)
    off = _chunk_data_offset(bag, 5)
    data = bytearray(bag.read_bytes())
    data[off : off + 8] = b"\xff" * 8  # the opcode and 7 bytes of the length of the first record: a huge length
    bag.write_bytes(bytes(data))
    ix = ImageStream(bag, ["/a/image"]).index()["/a/image"]
    assert len(ix) < 24 and "index lists 24 messages on /a/image" in ix.error and str(bag) in ix.error


@pytest.mark.parametrize("ext", [".db3", ".bag"])
def test_cut_db3_and_ros1_bags_are_clear_errors_at_opening(tmp_path, grey, ext):
    """rosbags cannot open these without their last bytes (sqlite's last pages, the ROS 1 index)."""
    bag = tmp_path / f"full{ext}"
    _big_bag(bag, grey)
    cut = tmp_path / f"cut{ext}"
    cut.write_bytes(bag.read_bytes()[: int(bag.stat().st_size * 0.6)])
    with pytest.raises(BagError, match="rosbag reindex" if ext == ".bag" else "cut short") as e:
        ImageStream(cut, ["/a/image"])
    assert str(cut) in str(e.value)


def test_missing_rosbags_is_one_line_with_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "rosbags", None)
    with pytest.raises(RosbagsMissing) as e:
        require_rosbags()
    assert 'pip install "markercl[ros]"' in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(RosbagsMissing):
        bag_topics("whatever.bag")


def test_importing_markercl_does_not_import_rosbags():
    code = (
        "import sys, markercl.ros, markercl.sim.bag, markercl.cli; "
        "sys.exit(1 if any(m == 'rosbags' or m.startswith('rosbags.') for m in sys.modules) else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_poses_from_bag_images_equal_poses_from_the_folder(sim):
    """The same frames solved from the bag and from the PNG folder give the same poses, bit for bit."""
    from markercl.dataset import load_dataset
    from markercl.pipeline import process_pair
    from markercl.sim.bag import write_simulation_bag

    ds = load_dataset(sim / "dataset.yaml")
    res = write_simulation_bag(sim, sim / "rec.mcap", overwrite=True)
    a = {f.stamp_ns: f.image for f in iter_images(res.bag, "/rig_a/camera/image_raw")}
    b = {f.stamp_ns: f.image for f in iter_images(res.bag, "/rig_b/camera/image_raw")}
    assert len(a) == len(b) == 6
    for k, t in enumerate(sorted(a)[:3]):
        name = f"{k:06d}"
        fa, fb = read_image(sim / "a" / f"{name}.png"), read_image(sim / "b" / f"{name}.png")
        assert np.array_equal(a[t], fa) and np.array_equal(b[t], fb)
        r_bag = process_pair(a[t], b[t], ds.a.rig, ds.b.rig)
        r_dir = process_pair(fa, fb, ds.a.rig, ds.b.rig)
        assert r_bag.status == r_dir.status
        if r_dir.has_pose:
            assert np.array_equal(r_bag.t_ab, r_dir.t_ab) and np.array_equal(r_bag.R_ab, r_dir.R_ab)
