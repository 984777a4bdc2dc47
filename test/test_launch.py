# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The launch file builds a LaunchDescription where ROS 2 launch exists."""

import ast
import importlib.util
from pathlib import Path

import pytest

LAUNCH = Path(__file__).resolve().parents[1] / 'launch' / 'dvgt2.launch.py'


def test_launch_file_is_valid_python_with_the_entry_point():
    tree = ast.parse(LAUNCH.read_text())
    names = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert 'generate_launch_description' in names


def test_launch_description_builds():
    pytest.importorskip('launch_ros', reason='launch/launch_ros come only with a full ROS 2 '
                        'install (not on PyPI, so not in the pip-only CI environment)')
    spec = importlib.util.spec_from_file_location('dvgt2_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    assert len(description.entities) >= 6
