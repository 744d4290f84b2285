# Copyright 2026 dialoc_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Every Python file's module docstring comes right after the header and opens with its purpose."""

import ast
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'scripts'))
import copyright as headers  # noqa: E402,I100  (scripts/copyright.py, not a package module)

HEADER_LINES = len(headers.header().splitlines())


def purpose_problem(path: Path) -> str | None:
    """Say what is wrong with the module docstring of ``path``, or None when there is nothing."""
    text = path.read_text(encoding='utf-8')
    lines = text.splitlines()
    start = 1 if lines and lines[0].startswith('#!') else 0
    rest = lines[start + HEADER_LINES:]
    while rest and not rest[0].strip():
        rest.pop(0)
    doc = ast.get_docstring(ast.parse(text), clean=True)
    if doc is None or not rest or not rest[0].lstrip('rRuU').startswith(('"""', "'''")):
        return 'no module docstring right after the licence header'
    summary = doc.strip().splitlines()
    if len(summary) > 1 and summary[1].strip():
        return f'its purpose runs past the first line: {summary[0]!r}'
    if not summary[0].strip().endswith('.'):
        return f'its first line is not a one-line purpose ending in a full stop: {summary[0]!r}'
    return None


def test_every_module_opens_with_its_purpose():
    """Check setup.py and every file under dialoc_ros/, test/, scripts/, launch/ says its use."""
    files = headers.python_files()
    assert len(files) > 50
    bad = [f'{p.relative_to(ROOT)}: {purpose_problem(p)}' for p in files if purpose_problem(p)]
    assert not bad, 'modules without a one-line purpose after the header:\n' + '\n'.join(bad)


def test_the_check_refuses_a_missing_late_or_long_purpose(tmp_path):
    """Check a file without a docstring, with code before it, or a two-line summary is refused."""
    path = tmp_path / 'x.py'
    good = ['"""One line that says what the module is for."""\n',
            '"""\nOne line that says what the module is for.\n\nMore after a blank line.\n"""\n']
    bad = {'import os\n': 'no module docstring',
           'import os\n"""Too late."""\n': 'no module docstring',
           '"""A purpose that\nruns on."""\n': 'runs past the first line',
           '"""No full stop"""\n': 'not a one-line purpose'}
    for body in good:
        path.write_text(headers.header() + '\n' + body, encoding='utf-8')
        assert purpose_problem(path) is None, body
    path.write_text('#!/usr/bin/env python3\n' + headers.header() + '\n' + good[0],
                    encoding='utf-8')
    assert purpose_problem(path) is None
    for body, why in bad.items():
        path.write_text(headers.header() + '\n' + body, encoding='utf-8')
        assert why in (purpose_problem(path) or ''), body
