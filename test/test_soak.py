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
The soak run: one node process, episodes back to back, one pose per turn, bounded memory.

The full run (300 episodes with the bundled checkpoint) is marked slow and left out of the
default test run: ``pytest -m slow test/test_soak.py`` or ``dialoc soak``.
"""

import os

from dialoc_ros.cli import main
from dialoc_ros.ros.harness import OUTPUTS
from dialoc_ros.ros.soak import soak, SoakResult
import pytest

# A DDS domain of this test process's own, so that two test runs on one machine never mix.
DOMAIN = 40 + (os.getpid() + 30) % 150


def test_soak_short_run(tiny_synth, tiny_checkpoint):
    """Check a short soak plays every turn once, a burst with every output, the hand-off."""
    result = soak(tiny_synth, episodes=6, checkpoint=str(tiny_checkpoint), warmup=2,
                  domain_id=DOMAIN, progress=False, burst_turns=40, handoff_confidence=0.0)
    assert result.episodes == 6 and result.turns > 6 + 40
    assert result.poses == result.turns and result.extra_poses == 0
    assert result.burst_turns == 40 and set(result.burst_outputs) == set(OUTPUTS)
    assert all(n == 40 for n in result.burst_outputs.values()), result.burst_outputs
    # With a hand-off threshold of 0 every dialog hands its pose to AMCL, as AMCL reads it.
    assert result.confident_dialogs == result.handed_dialogs == 6
    assert result.initial_poses >= 6 and result.bad_initial_poses == []
    assert result.node_errors == [] and result.exit_code == 0
    assert len(result.rss_mb) == 6 and all(r > 50 for r in result.rss_mb)
    assert result.ok


def test_soak_rules():
    """Check the pass rule: a missing or extra pose, an error or memory growth fail."""
    good = SoakResult(episodes=30, turns=90, poses=90, rss_mb=[400.0] * 30, exit_code=0)
    assert good.ok and good.rss_growth_mb == 0.0
    assert not SoakResult(turns=90, poses=89, rss_mb=[1.0], exit_code=0).ok
    assert not SoakResult(turns=90, poses=90, extra_poses=1, rss_mb=[1.0], exit_code=0).ok
    assert not SoakResult(turns=1, poses=1, node_errors=['x'], rss_mb=[1.0], exit_code=0).ok
    grown = SoakResult(turns=1, poses=1, rss_mb=[400.0] * 20 + [520.0], exit_code=0)
    assert grown.rss_growth_mb == 120.0 and not grown.ok
    assert not SoakResult(turns=1, poses=1, rss_mb=[1.0], exit_code=-9).ok
    assert not SoakResult(turns=1, poses=1, rss_mb=[1.0], exit_code=0, burst_turns=5,
                          burst_outputs={'pose': 5, 'heatmap': 4}).ok
    assert not SoakResult(turns=1, poses=1, rss_mb=[1.0], exit_code=0, confident_dialogs=2,
                          handed_dialogs=1).ok
    assert not SoakResult(turns=1, poses=1, rss_mb=[1.0], exit_code=0,
                          bad_initial_poses=['frame odom']).ok


def test_soak_command_names_bad_data(tmp_path, capsys):
    """Check dialoc soak on a folder that is no dataset fails with a clear error."""
    assert main(['soak', '--data', str(tmp_path), '--episodes', '1', '--quiet']) == 2
    assert str(tmp_path) in capsys.readouterr().err


@pytest.mark.slow
def test_soak_300_episodes(tmp_path):
    """Check the bundled checkpoint serves 300 episodes: one pose per turn, RSS within 100 MB."""
    assert main(['soak', '--episodes', '300', '--json', str(tmp_path / 'soak.json'),
                 '--quiet']) == 0
