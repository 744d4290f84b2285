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

"""Observers who are wrong once: the generator's wrong answer, and the robust Bayes update."""

from dataclasses import replace
import json
import math
from pathlib import Path

from dialoc_ros.cli import main
from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.synth.dialogs import plan_episode, room_holds
from dialoc_ros.data.synth.generate import _rng, generate, make_synth_building, PRESETS
from dialoc_ros.data.synth.wrong import choose_wrong, said_plan, wrong_versions
from dialoc_ros.model.config import Config, preset
from dialoc_ros.model.dialoc import floor_evidence, use_evidence_floor
from dialoc_ros.model.factory import build_model
import numpy as np
import pytest
import torch

TINY = PRESETS['tiny']
SPLITS = ('train', 'valSeen', 'valUnseen', 'test')


@pytest.fixture(scope='module')
def twins(tmp_path_factory) -> tuple[Path, Path]:
    """Generate the tiny benchmark clean and with a wrong answer wherever one can be."""
    base = tmp_path_factory.mktemp('wrong')
    generate(base / 'clean', seed=3, config=TINY, progress=False)
    generate(base / 'wrong', seed=3, config=replace(TINY, wrong_answer_share=1.0),
             progress=False)
    return base / 'clean', base / 'wrong'


def _read(path: Path):
    return json.loads(path.read_text(encoding='utf-8'))


def test_the_wrong_fact_contradicts_the_scene():
    """Check every wrong version is of the fact's kind and false where the observer stands."""
    sb = make_synth_building(3, 0, 0.5, set())
    scene, seen = sb.scene, set()
    for k in range(40):
        plan = plan_episode(_rng(3, 1, k), scene)
        wrong = choose_wrong(_rng(3, 41, k), scene, plan)
        if wrong is None:
            continue
        node = plan.turns[wrong.turn].path[-1]
        true = plan.turns[wrong.turn].facts[wrong.index]
        assert wrong.said.kind == true.kind and wrong.said != true
        if true.is_room_fact:
            assert room_holds(true, scene.rooms[scene.room_of(node)])
            assert not room_holds(wrong.said, scene.rooms[scene.room_of(node)])
        else:
            assert scene.node_holds(true, node) and not scene.node_holds(wrong.said, node)
        said = said_plan(plan, wrong)
        changed = [(t, i) for t, (a, b) in enumerate(zip(plan.turns, said.turns))
                   for i, (f, g) in enumerate(zip(a.facts, b.facts)) if f != g]
        assert changed == [(wrong.turn, wrong.index)], 'one fact of one turn'
        assert plan.turns[wrong.turn].facts[wrong.index] == true, 'the plan itself is kept'
        seen.add(true.kind)
    assert {'type', 'facing'} <= seen, seen
    window = next(f for f in plan.turns[0].facts)
    assert all(wrong_versions(scene, plan.turns[0].path[-1], f) == []
               for f in (replace(window, kind='window', values=(True,)),))


def test_twins_differ_only_in_one_answer_per_episode(twins):
    """Check the wrong root is the clean one but for one observer answer an episode."""
    clean, wrong = twins
    changed = 0
    for split in SPLITS:
        for name in ('way_splits', 'paraphrased'):
            a = _read(clean / name / f'{split}_data.json')
            b = _read(wrong / name / f'{split}_data.json')
            facts = _read(wrong / 'facts' / f'{split}_facts.json')['episodes']
            for x, y in zip(a, b, strict=True):
                assert {k: v for k, v in x.items() if 'ialogArray' not in k} == \
                    {k: v for k, v in y.items() if 'ialogArray' not in k}
                key = 'paraphrasedDialogArray' if name == 'paraphrased' else 'dialogArray'
                diff = [i for i, (p, q) in enumerate(zip(x[key], y[key], strict=True))
                        if p != q]
                marked = [t for t, turn in enumerate(facts[x['episodeId']]['turns'])
                          if 'wrong' in turn]
                assert len(marked) <= 1
                assert diff == [2 * t + 1 for t in marked], 'the observer message of that turn'
                changed += bool(diff)
    assert changed > 20, changed
    for split in SPLITS:
        a = _read(clean / 'facts' / f'{split}_facts.json')
        b = _read(wrong / 'facts' / f'{split}_facts.json')
        for turns in b['episodes'].values():
            for turn in turns['turns']:
                turn.pop('wrong', None)
        assert a == b, 'the facts keep the truth'
    for path in clean.rglob('*'):
        rel = path.relative_to(clean)
        if path.is_file() and rel.parts[0] not in ('way_splits', 'paraphrased', 'facts') \
                and rel.name != 'summary.json':
            assert path.read_bytes() == (wrong / rel).read_bytes(), rel
    assert 'wrong_answer_share' not in _read(clean / 'summary.json')['config']
    summary = _read(wrong / 'summary.json')
    assert summary['config']['wrong_answer_share'] == 1.0
    assert summary['splits']['valUnseen']['episodes_with_a_wrong_answer'] > 0


def test_the_facts_reader_names_the_wrong_fact(twins):
    """Check BenchmarkFacts reads the wrong fact beside the true ones, and none when clean."""
    clean, wrong = twins
    facts = BenchmarkFacts(wrong, 'valUnseen')
    marked = [(e, t) for e, turns in facts.turns.items() for t in turns if t.wrong]
    assert marked
    for _, turn in marked:
        index, said = turn.wrong
        assert said[0] == turn.facts[index][0] and said != turn.facts[index]
    assert not any(t.wrong for turns in BenchmarkFacts(clean, 'valUnseen').turns.values()
                   for t in turns)


def test_synth_flag_and_bad_share(tmp_path, capsys):
    """Check ``dialoc synth --wrong-answer-share`` reaches the config, and a bad share's line."""
    assert main(['synth', '--out', str(tmp_path / 'bad'), '--preset', 'tiny',
                 '--wrong-answer-share', '1.5', '--quiet']) == 2
    assert 'wrong_answer_share must be in [0, 1], got 1.5' in capsys.readouterr().err


def test_the_floor_lets_a_later_true_turn_recover_the_truth():
    """A hand-built three-cell dialog: the truth, a wrong turn against it, the truth again."""
    turns = torch.tensor([[0.0, -5.0, -30.0],      # truth (cell 0) or cell 1, not cell 2
                          [-40.0, 0.0, 0.0],       # the wrong answer: anywhere but the truth
                          [0.0, -3.0, -40.0]])     # the truth, cell 1 less likely
    evidence = turns[:, None, None, :]             # [T, B=1, H=1, W=3]
    plain = evidence.sum(0).flatten()
    assert int(plain.argmax()) == 1, 'without a floor the wrong turn wins for good'
    eps = 0.1
    floored = [floor_evidence(e, eps) for e in evidence]
    for f in floored:
        assert float(f.min()) >= math.log(eps) - 1e-6 and abs(float(f.max())) < 1e-6
    after_wrong = torch.softmax((floored[0] + floored[1]).flatten(), 0)
    assert float(after_wrong[0]) > 0.2, 'the truth keeps its share after the wrong turn'
    assert int(sum(floored).flatten().argmax()) == 0, 'the later true turn brings it back'
    assert torch.equal(floor_evidence(evidence[0], 0.0), evidence[0])


def test_the_model_evidence_floor_setting():
    """Check a Bayes model's evidence keeps the floor, 0 computes what it did, and the checks."""
    config = Config(model=replace(preset('test').model, accumulate='bayes', motion_kernel=3))
    model = build_model(config.model).eval()
    torch.manual_seed(0)
    h, w = model.input_hw
    maps, texts = torch.randn(1, 3, h, w), torch.randn(1, 3, 5, 384)
    masks = torch.ones(1, 3, 5, dtype=torch.bool)
    with torch.no_grad():
        before = model(maps, texts, masks)
        assert torch.equal(model(maps, texts, masks),
                           (use_evidence_floor(model, config, 0.0), model(maps, texts, masks))[1])
        assert torch.equal(before, model(maps, texts, masks))
        raw = model(maps, texts, masks, with_evidence=True)[1]
        floored_config = use_evidence_floor(model, config, 0.05)
        assert floored_config.model.evidence_floor == 0.05 == model.config.evidence_floor
        _, evidence = model(maps, texts, masks, with_evidence=True)
    assert torch.allclose(evidence, floor_evidence(raw.flatten(0, 1), 0.05).view_as(raw),
                          atol=1e-5)
    assert float(evidence.min()) >= math.log(0.05) - 1e-5
    with pytest.raises(ValueError, match='evidence_floor must be in'):
        use_evidence_floor(model, config, 1.0)
    with pytest.raises(ValueError, match="needs model.accumulate='bayes'"):
        replace(preset('test').model, evidence_floor=0.1)
    assert np.isclose(Config.from_dict(config.to_dict()).model.evidence_floor, 0.0)
