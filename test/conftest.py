# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures: the golden-vector folder and small models built in the test itself."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def golden_dir() -> Path | None:
    """Find the official-code golden vectors: $DVGT2_GOLDEN_DIR, else ../shared/golden."""
    candidates = [os.environ.get('DVGT2_GOLDEN_DIR'), ROOT.parent / 'shared' / 'golden']
    for candidate in candidates:
        if candidate and (Path(candidate) / 'tiny_state_dict.safetensors').is_file():
            return Path(candidate)
    return None


@pytest.fixture(scope='session')
def golden():
    """Path of the golden folder; skips the test when the folder is absent."""
    path = golden_dir()
    if path is None:
        pytest.skip('golden vectors not found (set DVGT2_GOLDEN_DIR or provide ../shared/golden)')
    return path
