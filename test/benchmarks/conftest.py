# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Shared fixture of the benchmark tests: the JSON record a command printed last."""

import json

import pytest


@pytest.fixture
def last_json(capsys):
    """Return a function that parses the last line printed so far as JSON."""
    def read():
        lines = capsys.readouterr().out.strip().splitlines()
        return json.loads(lines[-1])
    return read
