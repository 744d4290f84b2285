"""The ament pep257 docstring linter over the package and its tests."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """Check docstrings with the ament pep257 configuration."""
    rc = main(argv=['dialoc_ros', 'test'])
    assert rc == 0, 'Found docstring style errors / warnings'
