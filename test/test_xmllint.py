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

"""The XML of the package, as ament_xmllint checks it: well-formed, and package.xml valid."""

from pathlib import Path
import subprocess
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _xml_files() -> list[Path]:
    listed = subprocess.run(['git', 'ls-files', '*.xml', '*.xsd', '*.launch', '*.urdf',
                             '*.xacro', '*.sdf'], cwd=ROOT, capture_output=True, text=True)
    names = listed.stdout.split() if listed.returncode == 0 else []
    return sorted({ROOT / n for n in names} | {ROOT / 'package.xml'})


@pytest.mark.linter
@pytest.mark.xmllint
def test_xml_is_well_formed():
    """Check every XML file of the package parses (xmllint --noout)."""
    bad = []
    for path in _xml_files():
        try:
            ET.parse(path)
        except ET.ParseError as e:
            bad.append(f'{path.relative_to(ROOT)}: {e}')
    assert not bad, 'malformed XML:\n' + '\n'.join(bad)


@pytest.mark.linter
@pytest.mark.xmllint
def test_package_xml_is_a_valid_format_3_manifest():
    """Check package.xml against REP 149 (format 3) with catkin_pkg, warnings included."""
    from catkin_pkg.package import parse_package

    warnings: list[str] = []
    package = parse_package(ROOT / 'package.xml', warnings=warnings)
    package.validate(warnings=warnings)
    assert package.package_format == 3 and package.name == 'dialoc_ros'
    assert not warnings, 'package.xml: ' + '; '.join(warnings)
    assert [str(lic) for lic in package.licenses] == ['Apache-2.0']
