# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""cost_table ends with one JSON line holding the analytic costs of the released model."""

from dvgt2_ros.benchmarks import cost_table


def test_cost_table_output(last_json):
    assert cost_table.main(['--views', '8', '--windows', '4']) == 0
    record = last_json()
    eight = record['views']['8']
    assert eight['kv_cache_bytes_per_frame'] == 463_208_448
    assert round(eight['windows']['4']['flops']['total'] / 1e12, 1) == 16.5
    assert round(eight['growth']['16']['batch'] / 1e12) == 313


def test_unreadable_config_json_is_an_input_error(tmp_path, capsys):
    missing = tmp_path / 'nope.json'
    assert cost_table.main(['--config-json', str(missing)]) == 2
    assert f'cannot read official config {str(missing)!r}' in capsys.readouterr().err
