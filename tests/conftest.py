"""Shared test fixtures.

``shared_data`` points at ``../shared/data`` (read in place, never copied). Tests that
need it skip with a clear reason where it is absent. Set ``WOVENSCAN_SHARED_DATA`` to
use another location.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def _shared_data_dir() -> Path:
    env = os.environ.get("WOVENSCAN_SHARED_DATA")
    if env:
        return Path(env)
    return REPO.parent / "shared" / "data"


SHARED_DATA = _shared_data_dir()


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} is absent (set WOVENSCAN_SHARED_DATA)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def bunny_dir(shared_data) -> Path:
    d = shared_data / "stanford-bunny"
    if not d.is_dir():
        pytest.skip(f"{d} is absent: the Stanford bunny scans are needed for this test")
    return d


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
