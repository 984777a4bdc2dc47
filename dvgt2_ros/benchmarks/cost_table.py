# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""cost_table: analytic FLOPs and K/V-cache bytes per frame of a model size (no weights).

For the released model (default) at 6 and 8 views of 512x288: FLOPs per component and the
cache per frame for sliding windows W = 1..8, and how full-history streaming and batch
recompute grow with the frame index. Counting rules: model/cost.py (checked exactly against
torch's FlopCounterMode in the tests). Prints tables and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import sys

from dvgt2_ros.benchmarks.common import add_model_arguments, benchmark_parser, model_config
from dvgt2_ros.benchmarks.common import print_record
from dvgt2_ros.cli import run_main
from dvgt2_ros.model.cost import estimate_frame_flops, kv_cache_bytes
import torch

PROG = 'cost_table'
FRAMES = (1, 4, 16, 32, 64, 128)


def main(argv: list[str] | None = None) -> int:
    """Print the cost tables and one JSON line."""
    parser = benchmark_parser(PROG, __doc__)
    add_model_arguments(parser, 'dvgt2')
    parser.add_argument('--height', type=int, default=288)
    parser.add_argument('--width', type=int, default=512)
    parser.add_argument('--views', default='6,8')
    parser.add_argument('--windows', default='1,2,3,4,5,6,7,8')
    args = parser.parse_args(argv)
    return run_main(PROG, lambda: _run(args))


def _run(args: argparse.Namespace) -> int:
    """Print the tables of every view count and the record."""
    config = model_config(args)
    record = {'benchmark': 'analytic_cost', 'preset': config.name, 'height': args.height,
              'width': args.width, 'cache_dtype': 'bfloat16', 'views': {}}
    for views in (int(v) for v in args.views.split(',')):
        per_frame = kv_cache_bytes(config, views, args.height, args.width, 1, torch.bfloat16)
        print(f'\n{config.name}, {views} views {args.width}x{args.height}: '
              f'{config.tokens_per_view(args.height, args.width)} tokens per view, K/V cache '
              f'{per_frame / 1e6:.1f} MB per frame (bf16)')
        print(f'{"W":>3} {"TFLOP/frame":>12} {"cache MB (W frames)":>20}   components (TFLOP)')
        windows = {}
        for window in (int(w) for w in args.windows.split(',')):
            parts = estimate_frame_flops(config, views, args.height, args.width, window)
            cache = kv_cache_bytes(config, views, args.height, args.width, window,
                                   torch.bfloat16)
            windows[str(window)] = {'flops': parts, 'cache_bytes': cache}
            detail = ', '.join(f'{k} {v / 1e12:.3f}' for k, v in parts.items() if k != 'total')
            print(f'{window:>3} {parts["total"] / 1e12:>12.3f} {cache / 1e6:>20.1f}   {detail}')
        growth = {}
        print(f'{"t":>4} {"window W=4":>11} {"full history":>13} {"batch":>10}  TFLOP to produce '
              f'frame t; cache MB full history')
        for t in FRAMES:
            full = estimate_frame_flops(config, views, args.height, args.width, t,
                                        ego_frames=min(t, config.ego_head.max_frames))['total']
            batch = estimate_frame_flops(config, views, args.height, args.width, t,
                                         recomputed_frames=t,
                                         ego_frames=min(t, config.ego_head.max_frames))['total']
            window = estimate_frame_flops(config, views, args.height, args.width,
                                          min(t, 4))['total']
            cache = kv_cache_bytes(config, views, args.height, args.width, t, torch.bfloat16)
            growth[str(t)] = {'window_4': window, 'full_history': full, 'batch': batch,
                              'full_history_cache_bytes': cache}
            print(f'{t:>4} {window / 1e12:>11.2f} {full / 1e12:>13.2f} {batch / 1e12:>10.1f}  '
                  f'{cache / 1e6:.0f}')
        record['views'][str(views)] = {'kv_cache_bytes_per_frame': per_frame,
                                       'windows': windows, 'growth': growth}
    print_record(record)
    return 0


if __name__ == '__main__':
    sys.exit(main())
