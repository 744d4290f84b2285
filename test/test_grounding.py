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

"""scripts/evidence_grounding.py on a tiny Bayes-filter model and the tiny benchmark."""

from dataclasses import replace
import importlib.util
from pathlib import Path

from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.way import WayDataset
from dialoc_ros.model.config import preset
from dialoc_ros.model.factory import build_model
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location('evidence_grounding',
                                                  ROOT / 'scripts' / 'evidence_grounding.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_first_turn_evidence_is_the_belief_and_its_set_the_consistent_one(tiny_synth):
    """Check the report: turn 1's E_1 is B_1 on the same set; a later set is no smaller."""
    torch.manual_seed(0)
    config = preset('test')
    config = replace(config, model=replace(config.model, accumulate='bayes', motion_kernel=3))
    model = build_model(config.model)
    report = _script().grounding(model, config, WayDataset(tiny_synth),
                                 BenchmarkFacts(tiny_synth, 'valUnseen'), 'valUnseen', limit=12)
    first, later = report['first turns'], report['later turns']
    assert first['turns'] == 12 and later['turns'] > 0
    assert first['evidence_on_alone'] == pytest.approx(first['belief_on_consistent'], abs=2e-3)
    assert first['alone_share'] == first['consistent_share']
    assert later['alone_share'] >= later['consistent_share']
    assert 0 < later['evidence_on_alone'] <= 1 and later['evidence_lift'] > 0
    kinds = set(report) - {'first turns', 'later turns'}
    assert sum(report[k]['turns'] for k in kinds) == first['turns'] + later['turns']
