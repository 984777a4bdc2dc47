# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The benchmark commands: each prints a human summary and ends with one JSON line.

* :mod:`.streaming` -- ``benchmark_streaming``: latency, peak memory and cache per frame in the
  window, full-history and batch modes.
* :mod:`.node` -- ``benchmark_node``: the node's own per-frame cost, everything but the model.
* :mod:`.gpu` -- ``benchmark_gpu``: the full-size model on one accelerator (latency, MFU, memory).
* :mod:`.checkpoint` -- ``benchmark_checkpoint``: load time and peak RSS of a checkpoint.
* :mod:`.cost_table` -- ``cost_table``: analytic FLOPs and K/V-cache bytes (no weights).
* :mod:`.memory` -- :class:`PeakMemoryTracker`, peak tensor memory on any device.
* :mod:`.common` -- what the commands share: parser, model size, the closing JSON line.

Timings live here, never in tests (tests check the records' deterministic facts).
"""
