#!/usr/bin/env bash
# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
#
# The one prepared GPU check (< 5 minutes on an H100/H200): set up, run the CUDA test group and
# benchmark_gpu (full-size dvgt2, random weights, bf16, 8 views 512x288, W = 4 and full history),
# and write the figures to docs/benchmarks/gpu_<device>.{txt,json} (commit them).
#
#   bash scripts/gpu_check.sh            on the machine with the GPU
# Environment: GPU_CHECK_OUT (default docs/benchmarks), GPU_CHECK_BUDGET_S (full-history time
# budget, default 90).
set -Eeuo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
OUT=${GPU_CHECK_OUT:-$ROOT/docs/benchmarks}
STEP='start'
step() { STEP=$1; echo "==> [gpu_check] $1"; }
trap 'echo "gpu_check.sh: FAILED during step: $STEP" >&2' ERR

"$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-66}
python -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)' \
  || { echo 'gpu_check.sh: torch sees no CUDA device here' >&2; exit 2; }
name=$(python -c 'import torch; print(torch.cuda.get_device_name(0))' | tr -c 'A-Za-z0-9\n' '_')
mkdir -p "$OUT"

step "pytest -m cuda (bf16 streaming and parity, dtype auto, benchmark smoke, node on CUDA)"
(cd "$ROOT" && python -m pytest test/cuda -m cuda -q -rs -p no:cacheprovider) \
  | tee "$OUT/gpu_${name}_tests.txt"

step "benchmark_gpu (full-size, bf16) -> $OUT/gpu_${name}.txt"
benchmark_gpu --full-budget "${GPU_CHECK_BUDGET_S:-90}" | tee "$OUT/gpu_${name}.txt"
tail -n 1 "$OUT/gpu_${name}.txt" > "$OUT/gpu_${name}.json"
step "done: commit $OUT/gpu_${name}*"
