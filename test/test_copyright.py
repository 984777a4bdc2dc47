# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Licence header check (ament_copyright is not installable from PyPI, so the project owns it)."""

from pathlib import Path
import subprocess

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEADER = ('# Copyright 2026 The dvgt2_ros Authors', '# SPDX-License-Identifier: Apache-2.0')


def tracked_sources():
    """List the Python and shell sources (git-tracked, or the whole tree outside git)."""
    try:
        listing = ['git', 'ls-files', '--cached', '--others', '--exclude-standard']
        out = subprocess.run(listing, cwd=ROOT, check=True, capture_output=True,
                             text=True).stdout.split()
        files = [ROOT / name for name in out]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in ROOT.rglob('*') if '.venv' not in p.parts]
    return sorted(p for p in files
                  if p.is_file() and (p.suffix in ('.py', '.sh') or p.name == 'run'))


def header_lines(path):
    """First lines of a file after an optional shebang."""
    lines = path.read_text(encoding='utf-8').splitlines()[:4]
    if lines and lines[0].startswith('#!'):
        lines = lines[1:]
    return tuple(lines[:2])


@pytest.mark.copyright
@pytest.mark.linter
def test_every_source_has_the_licence_header():
    sources = tracked_sources()
    assert len(sources) > 10, f'expected the package sources, found {sources}'
    missing = [str(p.relative_to(ROOT)) for p in sources if header_lines(p) != HEADER]
    assert not missing, f'files without the Apache-2.0 header {HEADER}: {missing}'


@pytest.mark.copyright
@pytest.mark.linter
def test_licence_file_matches_package_xml():
    licence = (ROOT / 'LICENSE').read_text()
    assert licence.split('\n')[1].strip() == 'Apache License'
    assert 'Version 2.0, January 2004' in licence
    assert '<license>Apache-2.0</license>' in (ROOT / 'package.xml').read_text()
