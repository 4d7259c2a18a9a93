"""Shared test fixtures.

The real file-format samples live outside the project, in
``../shared/fixtures/formats/`` beside the checkout (or where
``MARKERCL_FIXTURES`` points); tests that need them skip, with the reason,
where the folder is absent. They are never copied into the project.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(os.environ.get("MARKERCL_FIXTURES", ROOT.parent / "shared" / "fixtures" / "formats"))


@pytest.fixture
def formats_dir() -> Path:
    """The folder of real format samples, or skip."""
    if not FIXTURES.is_dir():
        pytest.skip(f"real format samples not found at {FIXTURES} (set MARKERCL_FIXTURES)")
    return FIXTURES


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
