# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""benchmark_node (without the rclpy stage) times both decode paths of both rigs, one JSON line."""

from dvgt2_ros.benchmarks import node
from dvgt2_ros.cli import EXIT_USAGE

STAGES = ('sync', 'decode_resize', 'stack', 'cloud', 'messages', 'publish', 'total')


def test_node_benchmark_times_both_paths_in_one_run(last_json):
    assert node.main(['--repeats', '1', '--paths', 'exact,fast', '--no-publish',
                      '--model-widths', '64']) == 0
    record = last_json()
    assert record['benchmark'] == 'node_overhead' and record['messages_received'] == 0
    for rig in node.RIGS:
        for path in ('exact', 'fast'):
            stages = record[f'{rig}/{path}']
            assert all(stages[key] >= 0.0 for key in STAGES)
            assert stages['points_published'] > 0
        assert record[f'{rig}/exact_over_fast'] > 0
    row = record['untrained_tiny_6x1600x900']['64']
    assert row['model_hw'] == [32, 64] and row['model_ms'] > 0
    assert isinstance(row['keeps_2hz'], bool)


def test_node_benchmark_rejects_an_unknown_path(capsys):
    assert node.main(['--paths', 'exact,turbo', '--no-publish']) == EXIT_USAGE
    assert "'exact,turbo'" in capsys.readouterr().err
