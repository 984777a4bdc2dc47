# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The README stays true: its two commands exist, its generated tables are current."""

import ast
from pathlib import Path
import re
import subprocess
import sys

from dvgt2_ros.runtime.settings import markdown_table, PARAMETERS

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


def test_the_parameter_table_is_generated_from_the_declarations():
    table = README[README.index('### Parameters'):README.index('### Behaviour on bad input')]
    assert f'<!-- generated: parameters -->\n{markdown_table()}\n<!-- end: parameters -->' in table
    row = re.compile(r'^\| `(\w+)` \| .*? \| .*? \| (\w+) \|', re.M)
    rows = {m.group(1): m.group(2) for m in row.finditer(table)}
    assert list(rows) == [p.name for p in PARAMETERS]
    for parameter in PARAMETERS:
        assert rows[parameter.name] == ('live' if parameter.live else 'restart'), parameter.name


def test_every_generated_section_is_current():
    proc = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'update_readme.py'), '--check'],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_every_executable_is_documented():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    executables = next(ast.literal_eval(node.value) for node in ast.walk(tree)
                       if isinstance(node, ast.Assign)
                       and getattr(node.targets[0], 'id', '') == 'EXECUTABLES')
    for name in executables:
        assert f'`{name}' in README, name
