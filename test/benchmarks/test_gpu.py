# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""benchmark_gpu smoke-runs on the CPU with the tiny preset and reports its record."""

from dvgt2_ros.benchmarks import gpu


def test_gpu_benchmark_smoke_runs_on_cpu(last_json):
    assert gpu.main(['--preset', 'tiny', '--device', 'cpu', '--frames', '2',
                     '--warmup', '1', '--full-max-frames', '3', '--views', '2',
                     '--height', '32', '--width', '48']) == 0
    record = last_json()
    assert record['window']['cache_dtype'] == 'torch.bfloat16'
    assert len(record['full_history']['latency_ms']) == 3
    assert record['ring_vs_fifo_points_max_abs'] < 0.05     # slot order only (bf16)
    assert gpu.peak_flops('NVIDIA H100 80GB HBM3') == 989e12
    assert gpu.peak_flops('Some Future GPU') == 0.0
