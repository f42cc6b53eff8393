"""Shared fixtures. tests/core needs no bpy; tests/blender imports bpy through its own conftest."""

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture
def real_data() -> Path:
    """The folder of real datasets (UWSTEREO_REAL_DATA); the test is skipped without it."""
    root = os.environ.get("UWSTEREO_REAL_DATA")
    if not root or not Path(root).is_dir():
        pytest.skip("UWSTEREO_REAL_DATA is not set to the real-data folder (../shared/data)")
    return Path(root)
