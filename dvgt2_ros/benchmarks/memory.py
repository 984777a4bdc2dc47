# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Peak tensor memory of a piece of PyTorch code, on any device, allocator-independent.

CPU PyTorch has no allocator statistics and the RSS high-water mark never goes down, so the
tracker watches every op's outputs through a TorchDispatchMode: each new storage adds its bytes
while it is alive (a weakref finalizer subtracts them), and the peak is kept. Storages that
exist before the measured code (weights, caches) are not counted, add them yourself. About 2x
slower than the code itself; used by the benchmarks, never on a hot path.
"""

from __future__ import annotations

import weakref

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_flatten


class PeakMemoryTracker(TorchDispatchMode):
    """Context manager: `peak_bytes` = largest sum of live storages created inside it."""

    def __init__(self):
        super().__init__()
        self.live_bytes = 0
        self.peak_bytes = 0
        self._seen: dict[int, int] = {}

    def _release(self, key: int) -> None:
        self.live_bytes -= self._seen.pop(key, 0)

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        """Run the op, then account for the storages of its outputs."""
        out = func(*args, **(kwargs or {}))
        for tensor in tree_flatten(out)[0]:
            if not isinstance(tensor, torch.Tensor) or tensor.device.type == 'meta':
                continue
            storage = tensor.untyped_storage()
            key = storage.data_ptr()
            if key == 0 or key in self._seen:
                continue
            self._seen[key] = storage.nbytes()
            self.live_bytes += storage.nbytes()
            weakref.finalize(storage, self._release, key)
        self.peak_bytes = max(self.peak_bytes, self.live_bytes)
        return out
