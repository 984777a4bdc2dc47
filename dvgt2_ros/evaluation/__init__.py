# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Metrics of the DVGT-2 paper, the `evaluate` command and the benchmarks."""

from dvgt2_ros.evaluation.errors import EvaluationError

__all__ = ['EvaluationError']
