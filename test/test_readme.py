# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The README stays true: its two commands exist and its tables list every parameter."""

import ast
from pathlib import Path
import re

from dvgt2_ros.runtime.settings import DECLARATIONS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def test_the_two_fresh_machine_commands_come_first_and_exist():
    first_block = re.search(r'```bash\n(.*?)```', README, re.S).group(1).strip().splitlines()
    commands = [line.split('#')[0].split() for line in first_block]
    assert commands == [['bash', 'scripts/run_sample.sh'], ['bash', 'scripts/test.sh']]
    assert README.index('```bash') < 1200
    for _, script in commands:
        assert (ROOT / script).is_file()
    assert 'bash scripts/test.sh' in (ROOT / '.ci' / 'run').read_text()


def test_every_parameter_is_in_the_parameter_table():
    table = README[README.index('### Parameters'):README.index('### Behaviour on bad input')]
    row = re.compile(r'^\| `(\w+)` \| .*? \| (\w+) \|', re.M)
    rows = {m.group(1): m.group(2) for m in row.finditer(table)}
    assert set(rows) == set(DECLARATIONS)
    for name, (_, _, read_only, _) in DECLARATIONS.items():
        assert rows[name] == ('restart' if read_only else 'live'), name


def test_every_executable_is_documented():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    executables = next(ast.literal_eval(node.value) for node in ast.walk(tree)
                       if isinstance(node, ast.Assign)
                       and getattr(node.targets[0], 'id', '') == 'EXECUTABLES')
    for name in executables:
        assert f'`{name}' in README, name
