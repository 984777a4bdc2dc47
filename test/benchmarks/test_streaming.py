# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""benchmark_streaming runs and ends with one JSON line of the documented shape.

Timings are never asserted; what is checked are deterministic facts of the output: its
structure, the analytic FLOPs, and the memory behaviour of the three modes.
"""

import json

from dvgt2_ros.benchmarks import streaming


def test_streaming_benchmark_output(last_json, tmp_path):
    plot = tmp_path / 'plot.png'
    assert streaming.main([
        '--frames', '6', '--views', '2', '--height', '32', '--width', '48', '--window', '2',
        '--repeats', '1', '--batch-max-frames', '4', '--plot', str(plot)]) == 0
    record = last_json()
    assert plot.stat().st_size > 10_000
    for mode, frames in (('window', 6), ('full_history', 6), ('batch', 4)):
        data = record[mode]
        assert len(data['latency_ms']) == len(data['peak_bytes']) == len(
            data['cache_bytes']) == frames
    window, full = record['window'], record['full_history']
    assert len(set(window['cache_bytes'])) == 1                # preallocated ring: constant
    assert len(set(window['peak_bytes'][2:])) == 1             # and so is the peak after W
    per_frame = full['cache_bytes'][1] - full['cache_bytes'][0]
    assert all(b - a == per_frame for a, b in zip(full['cache_bytes'], full['cache_bytes'][1:]))
    assert window['flops'][1:] == [window['flops'][1]] * 5
    assert full['flops'][5] > full['flops'][4] > full['flops'][3]
    assert record['batch']['flops'][3] > 3 * record['batch']['flops'][0]


def test_unknown_mode_is_a_usage_error(capsys):
    assert streaming.main(['--modes', 'window,sideways']) == 2
    assert "benchmark_streaming: error: unknown modes ['sideways']" in capsys.readouterr().err


def test_onnxruntime_backend_runs_the_same_window_with_constant_state(capsys):
    rc = streaming.main(['--preset', 'tiny', '--frames', '6', '--views', '2', '--height', '32',
                         '--width', '48', '--window', '2', '--modes', 'window', '--backend',
                         'torch,onnxruntime', '--repeats', '1'])
    assert rc == 0
    record = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert record['backends'] == ['torch', 'onnxruntime']
    torch_run, onnx_run = record['window'], record['window_onnxruntime']
    assert len(torch_run['latency_ms']) == len(onnx_run['latency_ms']) == 6
    # the state is the same W-frame ring in both, constant from frame W on
    assert onnx_run['cache_bytes'] == torch_run['cache_bytes']
    assert len(set(onnx_run['cache_bytes'][1:])) == 1
    assert len(onnx_run['rss_bytes']) == 6 and all(b > 0 for b in onnx_run['rss_bytes'])
    assert set(record['ratio_onnxruntime_over_torch']) == {'latency_median', 'rss_last',
                                                           'cache_bytes'}
    assert record['ratio_onnxruntime_over_torch']['cache_bytes'] == 1.0
