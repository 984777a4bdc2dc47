# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""PeakMemoryTracker counts the storages alive at once, created inside it."""

from dvgt2_ros.benchmarks.memory import PeakMemoryTracker
import torch


def test_peak_memory_tracker_counts_live_storages():
    with PeakMemoryTracker() as tracker:
        a = torch.ones(1000, 1000)           # 4 MB
        b = a * 2                            # 4 MB, both alive
        del a
        c = b + 1                            # a freed before c exists
    assert tracker.peak_bytes == 8_000_000
    assert tracker.live_bytes == 8_000_000
    del b, c
