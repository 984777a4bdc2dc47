# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures: the golden-vector folder and small models built in the test itself."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def golden_dir() -> Path | None:
    """Find the official-code golden vectors.

    $DVGT2_GOLDEN_DIR when set (and then only there), else ../shared/golden beside the
    repository; None when that folder has no vectors.
    """
    configured = os.environ.get('DVGT2_GOLDEN_DIR')
    candidate = Path(configured) if configured else ROOT.parent / 'shared' / 'golden'
    return candidate if (candidate / 'tiny_state_dict.safetensors').is_file() else None


@pytest.fixture(scope='session')
def golden():
    """Path of the golden folder. Missing: a failure under CI=true, else a skip saying why."""
    path = golden_dir()
    if path is None:
        where = os.environ.get('DVGT2_GOLDEN_DIR') or str(ROOT.parent / 'shared' / 'golden')
        reason = (f'golden vectors not found in {where!r} (set DVGT2_GOLDEN_DIR to the '
                  'shared/golden folder)')
        if os.environ.get('CI'):
            pytest.fail(f'CI must run the golden parity tests: {reason}')
        pytest.skip(reason)
    return path
