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

"""Copyright and license, as ament_copyright checks them, and the LICENSE of package.xml."""

from pathlib import Path
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'scripts'))
import copyright as headers  # noqa: E402,I100  (scripts/copyright.py, not a package module)


@pytest.mark.copyright
@pytest.mark.linter
def test_every_python_file_has_the_copyright_header():
    """Check each Python file starts with the copyright line and the Apache-2.0 notice."""
    files = headers.python_files()
    assert len(files) > 50
    missing = [f'{p.relative_to(ROOT)}: {headers.problem(p)}' for p in files
               if headers.problem(p)]
    assert not missing, ('files without the header (python3 scripts/copyright.py --fix):\n'
                         + '\n'.join(missing))


def test_the_check_refuses_a_file_without_the_notice(tmp_path):
    """Check a copyright line alone, or none, is refused, and --fix's header passes."""
    path = tmp_path / 'x.py'
    path.write_text('"""A module."""\n')
    assert 'Copyright' in headers.problem(path)
    path.write_text('# Copyright 2026 someone\n\n"""A module."""\n')
    assert 'Apache-2.0' in headers.problem(path)
    path.write_text('#!/usr/bin/env python3\n"""A module."""\n')
    headers.fix(path)
    assert headers.problem(path) is None
    assert path.read_text().startswith('#!/usr/bin/env python3\n# Copyright ')


def test_license_file_matches_package_xml():
    """Check LICENSE is the Apache License 2.0 that package.xml and setup.py declare."""
    text = (ROOT / 'LICENSE').read_text(encoding='utf-8')
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'END OF TERMS AND CONDITIONS' in text
    assert [e.text for e in ET.parse(ROOT / 'package.xml').getroot().findall('license')] == [
        'Apache-2.0']
    assert "license='Apache-2.0'" in (ROOT / 'setup.py').read_text()
