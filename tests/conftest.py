"""Shared test fixtures.

The real file-format samples (Motive exports, OpenCV and ROS calibration
files written by other tools) are in ``tests/data/formats/``, copied with
their licences (``tests/data/formats/LICENSES.md``); ``MARKERCL_FIXTURES``
points the tests at another folder of such files.
"""

from __future__ import annotations

import os

# One BLAS thread: the suite runs small matrices, where a multi-threaded
# OpenBLAS on a loaded 2-core machine is hundreds of times slower. Must be set
# before numpy is first imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(os.environ.get("MARKERCL_FIXTURES", ROOT / "tests" / "data" / "formats"))


@pytest.fixture
def formats_dir() -> Path:
    """The folder of real format samples, or skip."""
    if not FIXTURES.is_dir():
        pytest.skip(f"real format samples not found at {FIXTURES} (set MARKERCL_FIXTURES)")
    return FIXTURES


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


def read_rrd(path, index: str = "frame"):
    """A saved rerun recording as one arrow table (columns ``/entity:Archetype:field``), read back with
    rerun's own server and catalog (the ``rerun-sdk[catalog]`` extra), or skip without it."""
    rr = pytest.importorskip("rerun")
    pytest.importorskip("datafusion", reason="reading an .rrd back needs the rerun-sdk[catalog] extra")
    with rr.server.Server(datasets={"run": [str(path)]}) as server:
        client = server.client()  # keep the client and the dataset alive while the query runs
        dataset = client.get_dataset("run")
        return dataset.reader(index=index).to_arrow_table()
