# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The benchmark scripts run and end with one JSON line of the documented shape.

Timings are never asserted; what is checked are deterministic facts of the output: its
structure, the analytic FLOPs, and the memory behaviour of the three modes.
"""

import json

from dvgt2_ros.evaluation import benchmark_gpu, benchmark_streaming, cost_table
from dvgt2_ros.evaluation.memory import PeakMemoryTracker
import torch


def last_json(capsys):
    lines = capsys.readouterr().out.strip().splitlines()
    return json.loads(lines[-1])


def test_streaming_benchmark_output(capsys, tmp_path):
    plot = tmp_path / 'plot.png'
    assert benchmark_streaming.main([
        '--frames', '6', '--views', '2', '--height', '32', '--width', '48', '--window', '2',
        '--repeats', '1', '--batch-max-frames', '4', '--plot', str(plot)]) == 0
    record = last_json(capsys)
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


def test_cost_table_output(capsys):
    assert cost_table.main(['--views', '8', '--windows', '4']) == 0
    record = last_json(capsys)
    eight = record['views']['8']
    assert eight['kv_cache_bytes_per_frame'] == 463_208_448
    assert round(eight['windows']['4']['flops']['total'] / 1e12, 1) == 16.5
    assert round(eight['growth']['16']['batch'] / 1e12) == 313


def test_gpu_benchmark_smoke_runs_on_cpu(capsys):
    assert benchmark_gpu.main(['--preset', 'tiny', '--device', 'cpu', '--frames', '2',
                               '--warmup', '1', '--full-max-frames', '3', '--views', '2',
                               '--height', '32', '--width', '48']) == 0
    record = last_json(capsys)
    assert record['window']['cache_dtype'] == 'torch.bfloat16'
    assert len(record['full_history']['latency_ms']) == 3
    assert record['ring_vs_fifo_points_max_abs'] < 0.05     # slot order only (bf16)
    assert benchmark_gpu.peak_flops('NVIDIA H100 80GB HBM3') == 989e12
    assert benchmark_gpu.peak_flops('Some Future GPU') == 0.0


def test_peak_memory_tracker_counts_live_storages():
    with PeakMemoryTracker() as tracker:
        a = torch.ones(1000, 1000)           # 4 MB
        b = a * 2                            # 4 MB, both alive
        del a
        c = b + 1                            # a freed before c exists
    assert tracker.peak_bytes == 8_000_000
    assert tracker.live_bytes == 8_000_000
    del b, c
