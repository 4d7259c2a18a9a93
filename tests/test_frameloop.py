"""The one frame loop: the prior rule, sources (folders and videos), order and workers."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from markercl.dataset import load_dataset
from markercl.frameloop import PRIOR_MAX_AGE, PriorTracker, run_frames
from markercl.frames import DatasetSource, FrameReadError
from markercl.io.calibration import save_camera
from tests.test_frames import CAM, HEAD


@dataclass(frozen=True)
class Sel:
    status: str
    name: int


def test_prior_is_the_last_ok_selection_of_the_previous_three_frames():
    tr = PriorTracker()
    seen = []
    for k, st in enumerate(["ok", "bad", "bad", "ok", "bad", "bad", "bad", "bad", "ok"]):
        seen.append(None if tr.prior is None else tr.prior.name)
        tr.push(Sel(st, k))
    # frame 1-3 see frame 0 (an ok frame 1, 2 or 3 frames back); frames 4-6 see frame 3; 7 and 8 none
    assert seen == [None, 0, 0, 0, 3, 3, 3, None, None]
    assert PRIOR_MAX_AGE == 3
    tr.push(None)  # a frame without any selection (unreadable) counts as a frame
    assert tr.prior is not None and tr.prior.name == 8


@dataclass(frozen=True)
class Echo:
    """A job that reports the frame and the prior it was given."""

    sequential: bool = False

    def process(self, item, prior):
        return Out(item, None if prior is None else prior.name, Sel("ok", item))


@dataclass(frozen=True)
class Out:
    frame: int
    prior: int | None
    selection: Sel


@pytest.mark.parametrize("workers", [1, 2])
def test_outcomes_come_in_order_and_the_prior_holds_within_a_chunk(workers):
    got = []
    used = run_frames(iter(range(32)), 32, Echo(), got.append, workers=workers, chunk=4)
    assert used == workers and [o.frame for o in got] == list(range(32))
    for o in got:
        if workers == 1 or o.frame % 4:  # one process: carried across chunks; a pool restarts at each chunk
            assert o.prior == (o.frame - 1 if o.frame else None)
        else:
            assert o.prior is None
    got = []
    assert run_frames(iter(range(6)), 6, Echo(sequential=True), got.append, workers=2) == 1
    assert [o.prior for o in got] == [None, 0, 1, 2, 3, 4]


def _video(path, n, value0=0):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48), isColor=False)
    for i in range(n):
        w.write(np.full((48, 64), value0 + 30 * i, np.uint8))
    w.release()


def test_video_source_decodes_in_order_with_each_cameras_times_and_skips(tmp_path):
    save_camera(CAM, tmp_path / "cam.yaml")
    _video(tmp_path / "a.avi", 5)
    _video(tmp_path / "b.avi", 4, value0=10)
    (tmp_path / "tb.csv").write_text("frame,timestamp\n" + "".join(f"{k},{0.015 + 0.1 * k}\n" for k in range(4)))
    (tmp_path / "dataset.yaml").write_text(HEAD % ("a.avi", "", "b.avi", ", timestamps: tb.csv") + "pairing: index\n")
    src = DatasetSource(load_dataset(tmp_path))
    assert src.decodes_in_order and len(src) == 5
    items = list(src.frames(skip={"000001"}))
    assert [it.frame for it in items] == ["000000", "000002", "000003", "000004"]
    it = items[1]
    np.testing.assert_allclose([it.time_a, it.time_b], [0.2, 0.215], atol=1e-9)
    img_a, img_b = it.images(None, None)
    assert abs(float(img_a.mean()) - 60) < 4 and abs(float(img_b.mean()) - 70) < 4
    # A's fifth frame has no partner in B: a status when the frame is processed, not an exception here
    last = items[-1]
    assert last.time_b is None
    with pytest.raises(FrameReadError) as ei:
        last.images(None, None)
    assert ei.value.status == "missing_image" and "camera B" in str(ei.value)
    with pytest.raises(FrameReadError) as ei:
        it.images((32, 32), None)
    assert ei.value.status == "wrong_image_size"


def test_folder_source_leaves_reading_to_the_worker(tmp_path):
    save_camera(CAM, tmp_path / "cam.yaml")
    for cam in ("a", "b"):
        (tmp_path / cam).mkdir()
        for k in range(3):
            cv2.imwrite(str(tmp_path / cam / f"{k:06d}.png"), np.full((48, 64), 20 * k, np.uint8))
    (tmp_path / "b" / "000001.png").write_bytes(b"broken")
    (tmp_path / "dataset.yaml").write_text(HEAD % ("a", "", "b", ""))
    src = DatasetSource(load_dataset(tmp_path))
    assert not src.decodes_in_order
    items = list(src.frames())
    assert all(it.image_a is None and it.image_b is None for it in items)
    assert items[2].images(None, None)[0].mean() == 40
    with pytest.raises(FrameReadError) as ei:
        items[1].images(None, None)
    assert ei.value.status == "unreadable_image"
