# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""MRoPE-I: interleaved multimodal rotary embedding over (t, y, x) token positions.

Frequency j (of D/2, inv_freq[j] = base^(-2j/D)) takes its position from y when j % 3 == 1 and
j < 3 * sections[1], from x when j % 3 == 2 and j < 3 * sections[2], and from t otherwise
(for D = 64, sections (12, 10, 10): y at 1, 4, ..., 28; x at 2, 5, ..., 29; t at 0, 3, ..., 27,
30, 31). The 32 angles are concatenated twice and applied rotate-half style.

Deliberate difference from the official code: angles are formed in float64 and reduced modulo
2 pi before the cast to float32. The official fp32 product t * inv_freq loses all precision once
the absolute frame index t is large (at t = 1e7 the fp32 spacing is ~1 rad), whereas attention
only needs index differences. With the reduction, a drive of any length rotates exactly like
its first frames, and cached keys never need to be re-rotated when the window slides.
"""

from __future__ import annotations

import math

import torch


class MRoPE:
    """Cos/sin tables for (t, y, x) positions (built on the CPU, moved to the caller's device).

    Not an nn.Module: it has no state in the checkpoint (the official `inv_freq` buffer is
    non-persistent), and keeping the frequencies on the CPU lets the tables be built in float64
    even for a model on the meta device or an accelerator.
    """

    def __init__(self, head_dim: int = 64, sections: tuple[int, int, int] = (12, 10, 10),
                 base: float = 1000.0):
        cpu = torch.device('cpu')
        half = head_dim // 2
        exponent = torch.arange(0, head_dim, 2, dtype=torch.float32, device=cpu) / head_dim
        self.inv_freq = 1.0 / (base ** exponent)                      # float32, as official
        j = torch.arange(half, device=cpu)
        self.axis = torch.zeros(half, dtype=torch.long, device=cpu)   # 0 = t
        self.axis[(j % 3 == 1) & (j < 3 * sections[1])] = 1            # y
        self.axis[(j % 3 == 2) & (j < 3 * sections[2])] = 2            # x

    def tables(self, positions: torch.Tensor, device: torch.device | str = 'cpu'
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Cos/sin for integer positions.

        Args:
            positions: [L, 3] int64 (t, y, x), on the CPU.
            device: where the float32 tables should live.

        Returns:
            (cos, sin), each [L, D] float32.
        """
        pos = positions.cpu().long().gather(1, self.axis[None].expand(len(positions), -1))
        angles = torch.remainder(pos.double() * self.inv_freq.double()[None], 2 * math.pi)
        angles = torch.cat((angles, angles), dim=-1)
        return angles.cos().float().to(device), angles.sin().float().to(device)

    @staticmethod
    def frame_positions(frame_indices: torch.Tensor, grid_h: int, grid_w: int,
                        num_special: int) -> torch.Tensor:
        """Token positions of whole frames.

        Args:
            frame_indices: [T] int64 temporal index of each frame.
            grid_h, grid_w: patch grid.
            num_special: ego + register tokens at the start of each view (13), placed at (t, 0, 0).

        Returns:
            [T * P, 3] int64 (t, y, x): patches at (t, i + 1, j + 1), row-major; frame-major.
        """
        cpu = torch.device('cpu')
        rows = torch.arange(grid_h, device=cpu).repeat_interleave(grid_w) + 1
        cols = torch.arange(grid_w, device=cpu).repeat(grid_h) + 1
        yx = torch.cat((torch.zeros(num_special, 2, dtype=torch.long, device=cpu),
                        torch.stack((rows, cols), dim=-1)), dim=0)         # [P, 2]
        per_view = yx.shape[0]
        t = frame_indices.long().cpu().repeat_interleave(per_view)[:, None]
        return torch.cat((t, yx.repeat(len(frame_indices), 1)), dim=-1)
