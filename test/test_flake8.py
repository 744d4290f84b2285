"""The ament flake8 linter over the package and its tests (ROS 2 style: 99 columns, quotes)."""

from ament_flake8.main import main_with_errors
import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    """Check code style with the ament flake8 configuration."""
    rc, errors = main_with_errors(argv=['dialoc_ros', 'test', 'setup.py'])
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
