# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""benchmark_node (without the rclpy stage) times every stage of both rigs, one JSON line."""

from dvgt2_ros.benchmarks import node

STAGES = ('sync', 'decode_resize', 'stack', 'cloud', 'messages', 'publish', 'total')


def test_node_benchmark_without_publishing(last_json):
    assert node.main(['--repeats', '1', '--backends', 'pil', '--no-publish']) == 0
    record = last_json()
    assert record['benchmark'] == 'node_overhead' and record['messages_received'] == 0
    for rig in node.RIGS:
        stages = record[f'{rig}/pil']
        assert all(stages[key] >= 0.0 for key in STAGES)
        assert stages['points_published'] > 0
