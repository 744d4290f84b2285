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

"""The README and docs/: relative links that resolve, and a README of manual length."""

from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r'\]\(([^)#\s]+)(#[^)]*)?\)')


def _pages() -> list[Path]:
    return [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md'))


def test_relative_links_resolve():
    """Check every relative link and picture of the README and docs/ names a file that exists."""
    broken = []
    for page in _pages():
        for target, _ in LINK.findall(page.read_text(encoding='utf-8')):
            if re.match(r'[a-z]+://', target):
                continue
            if not (page.parent / target).exists():
                broken.append(f'{page.relative_to(ROOT)}: {target}')
    assert not broken, 'broken links:\n' + '\n'.join(broken)


def test_readme_is_a_manual_not_a_history():
    """Check the README stays near 250 lines and names no run folders that are not here."""
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert len(text.splitlines()) <= 260
    for folder in re.findall(r'runs/([A-Za-z0-9_]+)/', text):
        assert folder in {'demo', 'my_run', 'bags7', 'replay7', 'eval7', 'random7',
                          'localize'}, folder
