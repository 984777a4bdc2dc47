# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The layer rule of CONTRIBUTING.md, checked on every import of every module (lazy ones too).

    base (errors, cli, json_io; geometry: numpy only) < model (torch) < export (onnx) <
    runtime (no ROS) < bag (rosbags, never rclpy) < training < ros (rclpy) <
    evaluation, benchmarks < fleet (Ray), viewer

A module may import the package's modules of its own layer and of the layers below, and the
third-party packages its layer is allowed; relative imports are not used.
"""

import ast
from pathlib import Path
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'dvgt2_ros'

#: Sub-package (or top-level module) -> rank. Equal ranks may import each other.
RANKS = {'': 0, 'errors': 0, 'cli': 0, 'json_io': 0, 'geometry': 0,
         'model': 1, 'export': 2, 'runtime': 3, 'bag': 4, 'training': 5, 'ros': 6,
         'evaluation': 7, 'benchmarks': 7, 'fleet': 8, 'viewer': 8}
#: Third-party top-level package -> the lowest rank allowed to import it.
THIRD_PARTY = {'numpy': 0, 'yaml': 3, 'PIL': 1, 'safetensors': 1, 'torch': 1, 'scipy': 1,
               'tqdm': 1, 'simplejpeg': 3, 'onnx': 2, 'onnxruntime': 2, 'onnxscript': 2,
               'rosbags': 4, 'matplotlib': 5, 'tensorboard': 5, 'mpl_toolkits': 5, 'rclpy': 6,
               'ament_index_python': 6,
               'builtin_interfaces': 6, 'diagnostic_msgs': 6, 'geometry_msgs': 6,
               'nav_msgs': 6, 'rcl_interfaces': 6, 'rosgraph_msgs': 6, 'sensor_msgs': 6,
               'std_msgs': 6, 'tf2_ros': 6, 'visualization_msgs': 6, 'ray': 8, 'viser': 8}
#: geometry is the bottom of the numeric stack: numpy and the standard library only.
GEOMETRY_ALLOWED = {'numpy'}


def layer_of(module: str) -> str:
    """'dvgt2_ros.bag.writer' -> 'bag'; 'dvgt2_ros' -> ''; 'dvgt2_ros.geometry' -> 'geometry'."""
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else ''


def modules():
    for path in sorted(PACKAGE.rglob('*.py')):
        rel = path.relative_to(ROOT).with_suffix('')
        name = '.'.join(p for p in rel.parts if p != '__init__')
        yield name, path


def imports_of(path: Path):
    """Every import in the file, lazy ones inside functions included: (module, line, level)."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno, 0
        elif isinstance(node, ast.ImportFrom):
            yield node.module or '', node.lineno, node.level


MODULES = list(modules())


def test_every_layer_is_known():
    unknown = {layer_of(name) for name, _ in MODULES} - set(RANKS)
    assert not unknown, f'add the new sub-package(s) {unknown} to RANKS and to CONTRIBUTING.md'


@pytest.mark.parametrize('name, path', MODULES, ids=[name for name, _ in MODULES])
def test_imports_respect_the_layers(name, path):
    rank = RANKS[layer_of(name)]
    problems = []
    for module, line, level in imports_of(path):
        where = f'{path.relative_to(ROOT)}:{line}'
        if level:
            problems.append(f'{where}: relative import (use the absolute dvgt2_ros.* name)')
            continue
        top = module.split('.')[0]
        if top == 'dvgt2_ros':
            target = layer_of(module)
            if target in RANKS and RANKS[target] > rank:
                problems.append(f'{where}: {layer_of(name) or "dvgt2_ros"} (rank {rank}) imports '
                                f'{module} (rank {RANKS[target]})')
        elif top in sys.stdlib_module_names or top == '__future__':
            continue
        elif top not in THIRD_PARTY:
            problems.append(f'{where}: {top} has no layer yet: add it to THIRD_PARTY')
        elif THIRD_PARTY[top] > rank:
            problems.append(f'{where}: {top} is for rank >= {THIRD_PARTY[top]}, this is {rank}')
        elif layer_of(name) == 'geometry' and top not in GEOMETRY_ALLOWED:
            problems.append(f'{where}: geometry imports {top} (numpy only)')
    assert not problems, '\n'.join(problems)


def test_the_rule_catches_a_violation(tmp_path):
    """The check itself can fail: a bag module importing rclpy and the ros layer."""
    bad = tmp_path / 'bad.py'
    bad.write_text('def f():\n    import rclpy\n    from dvgt2_ros.ros import messages\n'
                   '    from . import topics\n')
    found = list(imports_of(bad))
    assert ('rclpy', 2, 0) in found and ('dvgt2_ros.ros', 3, 0) in found
    assert ('', 4, 1) in found
    assert THIRD_PARTY['rclpy'] > RANKS['bag'] and RANKS['ros'] > RANKS['bag']
