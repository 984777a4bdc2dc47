# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""benchmark_checkpoint: a missing checkpoint is an input error (exit 2), named in one line."""

import json

from dvgt2_ros.benchmarks import checkpoint
import pytest


def test_missing_checkpoint_exits_2(tmp_path, capsys):
    missing = tmp_path / 'dvgt2.pt'
    assert checkpoint.main([str(missing), '--preset', 'tiny']) == 2
    err = capsys.readouterr().err
    assert f'checkpoint {str(missing)!r} does not exist' in err and err.count('\n') == 1


def test_nothing_to_load_is_a_usage_error():
    with pytest.raises(SystemExit) as exc:      # argparse's own usage error
        checkpoint.main([])
    assert exc.value.code == 2


def test_both_loads_are_measured_in_one_run(tmp_path, capsys):
    path = tmp_path / 'tiny.pt'
    assert checkpoint.main(['--make', str(path), '--preset', 'tiny', '--naive']) == 0
    record = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert record['parameters'] == record['naive']['parameters'] > 0
    assert record['checksum_finite'] and record['naive']['checksum_finite']
    assert record['checkpoint_bytes'] == path.stat().st_size
    assert set(record['naive_over_load_model']) == {'load_s', 'peak_rss'}
