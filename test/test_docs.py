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
