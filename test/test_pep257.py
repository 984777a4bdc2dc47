# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Docstring style (ament_pep257, Google convention) over the package, the tests and setup.py.

The package follows the Google convention (Args:/Returns:/Raises: sections, as VGGT and rosbags
do); constructor arguments are documented in the class docstring, so D107 is not required.
Test functions are named for what they check and need no docstrings (D100-D107 off in test/).
"""

from pathlib import Path

from ament_pep257.main import main
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257_package(monkeypatch):
    monkeypatch.chdir(ROOT)
    rc = main(argv=['--convention', 'google', '--add-ignore', 'D105', 'D107', '--',
                    'dvgt2_ros', 'setup.py', 'launch'])
    assert rc == 0, 'Found docstring style errors (see the output above)'


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257_tests(monkeypatch):
    monkeypatch.chdir(ROOT)
    rc = main(argv=['--convention', 'google', '--add-ignore', 'D100', 'D101', 'D102', 'D103',
                    'D104', 'D105', 'D106', 'D107', '--', 'test'])
    assert rc == 0, 'Found docstring style errors (see the output above)'
