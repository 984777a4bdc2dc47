#!/usr/bin/env python3
# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Regenerate the generated sections of README.md from their single sources.

A generated section sits between `<!-- generated: NAME -->` and `<!-- end: NAME -->`;
test/test_readme.py fails when a section differs from what its source generates.

    python scripts/update_readme.py          rewrite README.md in place
    python scripts/update_readme.py --check  exit 1 (naming the sections) when it is stale
"""

import argparse
from pathlib import Path
import re
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dvgt2_ros.runtime.settings import markdown_table  # noqa: E402 - after the path setup

#: name -> function returning the section's Markdown.
SECTIONS = {'parameters': markdown_table}


def render(readme: str) -> str:
    """Return `readme` with every generated section replaced by its current source."""
    for name, generate in SECTIONS.items():
        pattern = re.compile(rf'(<!-- generated: {name} -->\n).*?(<!-- end: {name} -->)', re.S)
        if not pattern.search(readme):
            raise SystemExit(f'update_readme: README.md has no generated section {name!r}')
        readme = pattern.sub(lambda m: m.group(1) + generate() + '\n' + m.group(2), readme)
    return readme


def main() -> int:
    """Rewrite or check README.md."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--check', action='store_true', help='only check; exit 1 when stale')
    args = parser.parse_args()
    path = ROOT / 'README.md'
    text = path.read_text(encoding='utf-8')
    new = render(text)
    if args.check:
        if new != text:
            print('update_readme: README.md is stale; run python scripts/update_readme.py')
            return 1
        return 0
    path.write_text(new, encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
