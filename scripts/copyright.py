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

"""
The copyright header every Python file of the package starts with, as ament_copyright wants it.

``python3 scripts/copyright.py`` lists the files without it (exit 1 if any);
``python3 scripts/copyright.py --fix`` puts it at the top of those files (after a shebang).
test/test_copyright.py runs the same check.
"""

from __future__ import annotations

from pathlib import Path
import re
import sys

ROOT = Path(__file__).resolve().parents[1]
HOLDER = 'dialoc_ros developers'
LICENSE_LINES = (
    'Licensed under the Apache License, Version 2.0 (the "License");',
    'you may not use this file except in compliance with the License.',
    'You may obtain a copy of the License at',
    '',
    '    http://www.apache.org/licenses/LICENSE-2.0',
    '',
    'Unless required by applicable law or agreed to in writing, software',
    'distributed under the License is distributed on an "AS IS" BASIS,',
    'WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.',
    'See the License for the specific language governing permissions and',
    'limitations under the License.',
)
COPYRIGHT = re.compile(r'^# Copyright (\d{4})(-\d{4})? (.+)$')
FOLDERS = ('dialoc_ros', 'test', 'scripts', 'launch')


def header(year: int = 2026) -> str:
    """Return the header: the copyright line, then the Apache-2.0 notice, as comments."""
    lines = [f'# Copyright {year} {HOLDER}', '#']
    lines += [f'# {line}'.rstrip() for line in LICENSE_LINES]
    return '\n'.join(lines) + '\n'


def python_files(root: Path = ROOT) -> list[Path]:
    """Return the package's Python files: setup.py and those under ``FOLDERS``."""
    files = [root / 'setup.py']
    for folder in FOLDERS:
        files += sorted((root / folder).rglob('*.py')) if (root / folder).is_dir() else []
    return [f for f in files if f.is_file()]


def problem(path: Path) -> str | None:
    """Say what is wrong with the header of ``path``, or None when it has one."""
    lines = path.read_text(encoding='utf-8').splitlines()
    if lines and lines[0].startswith('#!'):
        lines = lines[1:]
    if not lines or not COPYRIGHT.match(lines[0]):
        return 'no "# Copyright YEAR HOLDER" first line'
    notice = [line[2:] if line.startswith('# ') else line.lstrip('#') for line in lines[2:13]]
    if tuple(notice) != LICENSE_LINES:
        return 'no Apache-2.0 notice under the copyright line'
    return None


def fix(path: Path) -> None:
    """Put the header at the top of ``path`` (after a shebang)."""
    text = path.read_text(encoding='utf-8')
    shebang = ''
    if text.startswith('#!'):
        shebang, _, text = text.partition('\n')
        shebang += '\n'
    path.write_text(shebang + header() + ('\n' if text.strip() else '') + text, encoding='utf-8')


def main(argv: list[str]) -> int:
    """Check (or with --fix, add) the headers; return 1 when a file is left without one."""
    missing = [(p, problem(p)) for p in python_files() if problem(p)]
    if '--fix' in argv:
        for path, _ in missing:
            fix(path)
        missing = [(p, problem(p)) for p, _ in missing if problem(p)]
    for path, why in missing:
        print(f'{path.relative_to(ROOT)}: {why}')
    return 1 if missing else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
