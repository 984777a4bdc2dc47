# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The closing JSON line of every benchmark: compact, strict (NaN -> null), also to a file."""

import argparse
import json

from dvgt2_ros.benchmarks.common import add_model_arguments, benchmark_parser, model_config
from dvgt2_ros.benchmarks.common import print_record
import numpy as np


def test_print_record_is_one_strict_compact_line(capsys, tmp_path):
    out = tmp_path / 'record.json'
    print_record({'benchmark': 'x', 'latency_ms': [1.5, float('nan')], 'n': np.int64(3)}, out)
    line = capsys.readouterr().out
    assert line == '{"benchmark":"x","latency_ms":[1.5,null],"n":3}\n'
    assert out.read_text() == line
    assert json.loads(line)['latency_ms'][1] is None


def test_parser_and_model_config():
    parser = benchmark_parser('tool', 'First paragraph.\n\nSecond paragraph.')
    add_model_arguments(parser, 'tiny')
    assert parser.description == 'First paragraph.'
    args = parser.parse_args([])
    assert isinstance(args, argparse.Namespace) and args.config_json is None
    assert model_config(args).name == 'tiny'
    parser = benchmark_parser('tool', 'Doc.')
    add_model_arguments(parser, 'tiny', config_json=False)
    assert not hasattr(parser.parse_args([]), 'config_json')
