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

"""The ament flake8 linter over the package and its tests (ROS 2 style: 99 columns, quotes)."""

import json
from pathlib import Path
import subprocess
import sys

import pytest

# flake8 checks files in forked worker processes. Forked from this test process, which holds
# torch's, OpenCV's and rclpy's threads by the time the suite reaches this test, the workers
# crashed in a loop; a fresh interpreter forks safely.
CHECK = """
import json
from ament_flake8.main import main_with_errors
rc, errors = main_with_errors(argv=['dialoc_ros', 'test', 'setup.py'])
print(json.dumps([rc, errors]))
"""


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    """Check code style with the ament flake8 configuration."""
    root = Path(__file__).resolve().parents[1]
    result = subprocess.run([sys.executable, '-c', CHECK], capture_output=True, text=True,
                            cwd=root, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    rc, errors = json.loads(result.stdout.strip().splitlines()[-1])
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
