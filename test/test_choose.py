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

"""Choosing the next question: the answer model, the expected gain, and dialoc coop."""

import json

from dialoc_ros.cli import main
from dialoc_ros.data.way import WayDataset
from dialoc_ros.localizer.choose import answer_model, answer_text, QuestionChooser
from dialoc_ros.localizer.coop import turns_to_reach
from dialoc_ros.localizer.maps import from_image
from dialoc_ros.localizer.questions import question
from dialoc_ros.localizer.session import LocalizerSession
import numpy as np
import pytest

QIDS = ('type', 'window', 'doors', 'position', 'has:sofa')


@pytest.fixture(scope='module')
def chooser(tiny_synth, tiny_checkpoint):
    """Prepare a chooser of a few questions on a valUnseen floor plan (untrained model)."""
    dataset = WayDataset(tiny_synth)
    e = dataset.episodes('valUnseen')[0]
    floor = e.final.floor
    grid = from_image(dataset.load_map(e.scan, floor), 1.0 / dataset.px_per_m(e.scan, floor))
    session = LocalizerSession(str(tiny_checkpoint))
    session.set_map(grid)
    nodes = dataset.scan_nodes(e.scan)
    on = nodes.on_floor(floor)
    session.set_waypoints(grid.pixels_to_metres(nodes.pixels_xy[on, 0], nodes.pixels_xy[on, 1]))
    c = QuestionChooser(session, [question(q) for q in QIDS], answers='evidence')
    c.prepare()
    return c


def _entropy(p):
    p = p[p > 0]
    return -(p * np.log(p)).sum()


def test_answer_model_is_a_distribution_over_answers(chooser):
    """Check p(a | x) sums to 1 over each question's answers at every waypoint."""
    r = chooser.answer_model
    ends = list(chooser.starts[1:]) + [len(r)]
    for s, t, q in zip(chooser.starts, ends, chooser.questions):
        assert t - s == len(q.answers())
        assert np.allclose(r[s:t].sum(0), 1.0) and (r[s:t] > 0).all()


def test_the_bank_read_in_slices_is_the_bank_read_at_once(chooser):
    """Check preparing() slice by slice gives prepare()'s answer model, ready only at the end."""
    sliced = QuestionChooser(chooser.session, chooser.questions, answers='evidence',
                             batch_size=3)
    slices = sliced.preparing()
    count = 0
    for _ in slices:
        assert not sliced.ready
        count += 1
    texts = len(sliced._texts()[0])
    assert sliced.ready and count >= -(-texts // 3)          # one slice per batch at least
    assert np.allclose(sliced.answer_model, chooser.answer_model, atol=1e-6)
    assert np.allclose(sliced.evidence_maps, chooser.evidence_maps, atol=1e-6)
    assert sliced.prepare_s > 0


def test_evidence_is_the_turn_read_alone_from_the_start(chooser):
    """Check the batched precompute equals the session's belief after that one turn."""
    session = chooser.session
    texts = [answer_text(question('type'), a) for a in question('type').answers()[:3]]
    texts.append(answer_text(question('has:sofa'), question('has:sofa').answers()[0]))
    batched = chooser.evidence(texts)
    for text, row in zip(texts, batched):
        session.reset()
        alone = chooser.node_belief(session.add_turn(text).probabilities)
        assert np.allclose(row, alone, atol=1e-5)
    session.reset()


def test_gains_are_the_expected_narrowing(chooser):
    """Check both criteria against the posterior of every answer computed one by one."""
    rng = np.random.default_rng(0)
    n = len(chooser.session.waypoints_xy)
    belief = rng.dirichlet(np.full(n, 0.3))
    default = chooser.criterion
    try:
        chooser.criterion = 'entropy'
        entropy = chooser.scores(belief)
        chooser.criterion = 'acc5'
        acc5 = chooser.scores(belief)
    finally:
        chooser.criterion = default
    within = chooser._within
    r = chooser.answer_model
    ends = list(chooser.starts[1:]) + [len(r)]
    for i, (s, t) in enumerate(zip(chooser.starts, ends)):
        expected_h, expected_mass = 0.0, 0.0
        for a in range(s, t):
            p_a = float(r[a] @ belief)
            post = r[a] * belief / p_a
            expected_h += p_a * _entropy(post)
            expected_mass += p_a * (post @ within).max()
        assert entropy[i] == pytest.approx(_entropy(belief) - expected_h, abs=1e-9)
        assert acc5[i] == pytest.approx(expected_mass - (belief @ within).max(), abs=1e-9)
        assert entropy[i] >= -1e-12


def test_suggestion_skips_asked_questions(chooser):
    """Check the proposal is the best question not asked yet, in one of its wordings."""
    first = chooser.suggest(None)
    assert first.gain == max(first.scores.values())
    second = chooser.suggest(None, asked=[first.question.qid], rng=np.random.default_rng(1))
    assert second.question.qid != first.question.qid
    assert second.wording in second.question.wordings
    everything = chooser.suggest(None, asked=list(QIDS))
    assert everything.question.qid == first.question.qid


def test_answer_model_priors():
    """Check the frequency prior sets p(a) where evidence is flat, and EM recovers weights."""
    flat = np.full((2, 4), 0.25)
    assert np.allclose(answer_model(flat, np.array([0.9, 0.1])), [[0.9] * 4, [0.1] * 4])
    e = np.array([[0.5, 0.5, 0.0, 0.0], [0.0, 0.0, 0.5, 0.5]]) + 1e-9
    assert np.allclose(answer_model(e, 'em')[:, 0], [1.0, 0.0], atol=1e-6)


def test_turns_to_reach():
    """Check the first turn within 5 m, and turns + 1 for never."""
    errors = np.array([[9.0, 4.0, 1.0], [3.0, 8.0, 8.0], [7.0, 7.0, 7.0]])
    assert turns_to_reach(errors).tolist() == [2, 1, 4]


def test_coop_command(tiny_synth, tiny_checkpoint, tmp_path, capsys):
    """Check dialoc coop plays the three policies and writes what it says."""
    out = tmp_path / 'coop'
    assert main(['coop', '--data', str(tiny_synth), '--split', 'valUnseen', '--turns', '2',
                 '--limit', '3', '--checkpoint', str(tiny_checkpoint), '--out', str(out),
                 '--questions', *QIDS, '--quiet']) == 0
    assert 'chosen_minus_dataset' in capsys.readouterr().out
    metrics = json.loads((out / 'metrics.json').read_text())
    assert set(metrics['policies']) == {'chosen', 'dataset', 'random'}
    for entry in metrics['policies'].values():
        assert [r['turn'] for r in entry['by_turn']] == [1, 2]
        assert entry['by_turn'][0]['count'] == 3
    assert metrics['paired']['chosen_minus_random']['turns_to_5m']['count'] == 3
    assert (out / 'coop_acc5.png').stat().st_size > 0
    dataset = WayDataset(tiny_synth)
    episodes = dataset.episodes('valUnseen')[:3]
    dialogs = json.loads((out / 'dialogs.json').read_text())
    for policy in ('chosen', 'dataset', 'random'):
        predictions = json.loads((out / f'predictions_{policy}.json').read_text())
        assert list(predictions) == [e.episode_id for e in episodes]
        assert all(len(p['turns']) == 2 for p in predictions.values())
    for e in episodes:
        played = dialogs['dataset'][e.episode_id]['turns']
        assert played[0]['locator'] == e.turns[0][0]
        chosen = [t['question'] for t in dialogs['chosen'][e.episode_id]['turns']]
        assert len(set(chosen)) == 2
        nodes = dataset.scan_nodes(e.scan)
        for t in played:
            d = nodes.geodesic_m[nodes.index[e.nav_path[0]], nodes.index[t['viewpoint']]]
            assert t['error_m'] == pytest.approx(d, abs=1e-3)


def test_a_bayes_filter_model_gives_the_same_evidence(tiny_synth, tmp_path):
    """Check a model whose state is a tuple (issue 18's Bayes filter) reads answers as turns."""
    import torch

    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.factory import build_model
    from dialoc_ros.model.config import ModelConfig, override, preset

    if 'accumulate' not in ModelConfig.__dataclass_fields__:
        pytest.skip('this checkout has no Bayes-filter DiaLoc-e (model.accumulate)')
    torch.manual_seed(0)
    config = override(preset('test'), ['model.accumulate=bayes'])
    path = tmp_path / 'bayes.pt'
    checkpoint.save(path, build_model(config.model), config)
    dataset = WayDataset(tiny_synth)
    e = dataset.episodes('valUnseen')[0]
    grid = from_image(dataset.load_map(e.scan, e.final.floor),
                      1.0 / dataset.px_per_m(e.scan, e.final.floor))
    session = LocalizerSession(str(path))
    session.set_map(grid)
    c = QuestionChooser(session, [question(q) for q in QIDS])
    c.prepare()
    text = answer_text(question('window'), question('window').answers()[1])
    row = c.evidence([text, answer_text(question('type'), question('type').answers()[0])])[0]
    alone = c.node_belief(session.add_turn(text).probabilities)
    assert np.allclose(row, alone, atol=1e-5)
    assert c.suggest(session.add_turn('Observer: a sofa').probabilities).question.qid in QIDS


def test_the_default_chooser_proposes_no_through_questions(chooser):
    """Check the default bank leaves out NOT_PROPOSED kinds, which the bank still asks."""
    from dialoc_ros.localizer.choose import (
        DEFAULT_ANSWERS, DEFAULT_CRITERION, NOT_PROPOSED, proposable)
    from dialoc_ros.localizer.questions import choosable

    kinds = {q.kind for q in proposable()}
    assert NOT_PROPOSED and not kinds & set(NOT_PROPOSED)
    assert {q.kind for q in choosable()} - kinds == set(NOT_PROPOSED)
    default = QuestionChooser(chooser.session)
    assert default.questions == proposable() and default.criterion == DEFAULT_CRITERION
    assert default.answers == DEFAULT_ANSWERS == 'map'


@pytest.mark.parametrize('style', ['floorplan', 'occupancy'])
def test_the_maps_answers_are_the_observers(tiny_synth, tiny_checkpoint, style):
    """Check p(a | x) read from the map puts most mass on what the observer says at x."""
    from dialoc_ros.data.synth.observer import load_scenes, node_of, true_answers
    from dialoc_ros.localizer.choose import MAP_FLOOR

    dataset = WayDataset(tiny_synth)
    scenes = load_scenes(tiny_synth)
    session = LocalizerSession(str(tiny_checkpoint))
    right, count = {}, {}
    for scan in sorted({e.scan for e in dataset.episodes('valUnseen')}):
        floor = 0
        grid = from_image(dataset.load_map(scan, floor, style), 1.0 / dataset.px_per_m(scan, 0))
        session.set_map(grid)
        nodes = dataset.scan_nodes(scan)
        on = nodes.on_floor(floor)
        session.set_waypoints(grid.pixels_to_metres(nodes.pixels_xy[on, 0],
                                                    nodes.pixels_xy[on, 1]))
        c = QuestionChooser(session, [question(q) for q in QIDS], answers='map')
        c.prepare()
        evidence = QuestionChooser(session, [question(q) for q in QIDS], answers='evidence')
        evidence.prepare()
        ends = list(c.starts[1:]) + [len(c.answer_model)]
        for s, t, q in zip(c.starts, ends, c.questions):
            rows = c.answer_model[s:t]
            assert np.allclose(rows.sum(0), 1.0)
            if q.kind == 'type' or (q.kind == 'window' and style == 'occupancy') or \
                    q.kind == 'has':                 # no reader, no window drawn, not a map kind
                assert not c.map_rows[s:t].any()
                assert np.allclose(rows, evidence.answer_model[s:t])
                continue
            assert c.map_rows[s:t].all() and rows.max() == pytest.approx(1 - MAP_FLOOR * (
                1 - 1 / (t - s)))
            answers = q.answers()
            for j, viewpoint in enumerate(np.array(nodes.viewpoints)[on]):
                node = node_of(scenes[scan], viewpoint)
                if scenes[scan].room_of(node) == 0 and q.kind == 'position':
                    continue                          # the hallway: corner or not is loose
                said = answers[int(rows[:, j].argmax())]
                right[q.kind] = right.get(q.kind, 0) + (
                    said in true_answers(scenes[scan], node, q.kind, q.subject))
                count[q.kind] = count.get(q.kind, 0) + 1
    share = {k: right[k] / count[k] for k in count}
    assert set(share) == ({'doors', 'position', 'window'} if style == 'floorplan'
                          else {'doors', 'position'})
    assert all(v > 0.85 for v in share.values()), share


def test_the_models_update_scores_as_the_ideal_one_when_they_agree(chooser):
    """Check update='model' gives the answer model's gains when the model updates as it says."""
    rng = np.random.default_rng(1)
    belief = rng.dirichlet(np.full(len(chooser.session.waypoints_xy), 0.3))
    ideal = chooser.scores(belief)
    keep = chooser.likelihood, chooser.update
    try:
        chooser.update = 'model'
        chooser.likelihood = chooser.answer_model * 7.0      # any scale: only argmaxes matter
        assert np.allclose(chooser.scores(belief), ideal)
        chooser.likelihood = np.ones_like(chooser.answer_model)   # an update that moves nothing
        stay = chooser.scores(belief)
        assert np.all(stay <= ideal + 1e-12) and stay == pytest.approx(0.0, abs=1e-12)
    finally:
        chooser.likelihood, chooser.update = keep
    assert chooser.update == 'answers' and chooser.likelihood is None   # made only when used
    real = QuestionChooser(chooser.session, [question(q) for q in QIDS], answers='evidence',
                           update='model')
    real.prepare()
    assert real.likelihood.shape == real.evidence_maps.shape and (real.likelihood > 0).all()
    assert np.allclose(real.answer_model, chooser.answer_model)
    with pytest.raises(ValueError, match='acc5 criterion only'):
        QuestionChooser(chooser.session, criterion='entropy', update='model')
    with pytest.raises(ValueError, match="answers 'oracle'"):
        QuestionChooser(chooser.session, answers='oracle')


def test_stepped_gains_are_the_models_own_steps(chooser):
    """Check update='step': real steps, at most the ideal gain, and the bound loses nothing."""
    from dialoc_ros.localizer.choose import STEP_MIN_P

    session = chooser.session
    n = len(session.waypoints_xy)
    stepper = QuestionChooser(session, chooser.questions, answers='evidence', update='step',
                              lookahead=len(chooser.questions))
    stepper.prepare()
    belief = np.random.default_rng(2).dirichlet(np.full(n, 0.5))
    ideal = stepper.scores(belief)
    ends = list(stepper.starts[1:]) + [len(stepper.answer_model)]
    session.reset()
    every = stepper.stepped_gains(belief, np.full(len(ideal), np.inf), range(len(ideal)))
    assert len(stepper.stepped) == len(ideal) and np.all(every <= ideal + 1e-12)
    now = (belief @ stepper._within).max()
    for i, (s, t) in enumerate(zip(stepper.starts, ends)):   # before a turn: E_a is the step
        joint = stepper.answer_model[s:t] * belief[None]
        near = joint @ stepper._within
        picks = [int((stepper.evidence_maps[s + a] @ stepper._within).argmax())
                 if joint[a].sum() >= STEP_MIN_P else int((belief @ stepper._within).argmax())
                 for a in range(t - s)]
        assert every[i] == pytest.approx(near[np.arange(t - s), picks].sum() - now)
    bounded = stepper.suggest(None)              # flat start; the bound may stop early
    flat = np.full(n, 1.0 / n)
    full = stepper.stepped_gains(flat, np.full(len(ideal), np.inf), range(len(ideal)))
    picked = stepper.questions.index(bounded.question)    # the best (of equals: any one)
    assert full[picked] == pytest.approx(full.max(), abs=1e-12)
    assert bounded.gain == pytest.approx(full.max(), abs=1e-12)
    # After a turn the step starts from the session's state: the belief it would then hold.
    text = answer_text(question('type'), question('type').answers()[1])
    session.add_turn(answer_text(question('doors'), question('doors').answers()[0]))
    ahead = stepper.evidence([text], session.state)[0]
    after = stepper.node_belief(session.add_turn(text).probabilities)
    assert np.allclose(ahead, after, atol=1e-5)
    session.reset()
    with pytest.raises(ValueError, match='acc5 criterion only'):
        QuestionChooser(session, criterion='entropy', update='step')
    with pytest.raises(ValueError, match='lookahead must be at least 1'):
        QuestionChooser(session, update='step', lookahead=0)


def test_the_first_question_can_start_from_the_models_belief(chooser):
    """Check start='model' scores the first question against E_0, the default a flat belief."""
    session = chooser.session
    session.reset()
    first = session.model.heatmap(session.model.initial_state(session.encoded)).float()
    e0 = chooser.node_belief(first.softmax(-1).detach() if first.dim() == 2 else
                             first.flatten(1).softmax(1).view_as(first)[0].detach())
    assert np.allclose(chooser.initial, e0) and chooser.initial.sum() == pytest.approx(1.0)
    model = QuestionChooser(session, chooser.questions, answers='evidence', start='model')
    model.prepare()
    assert model.suggest(None).scores == pytest.approx(
        dict(zip([q.qid for q in model.questions], model.scores(model.initial))))
    n = len(session.waypoints_xy)
    assert chooser.suggest(None).scores == pytest.approx(
        dict(zip([q.qid for q in chooser.questions], chooser.scores(np.full(n, 1.0 / n)))))
    with pytest.raises(ValueError, match="start 'end'"):
        QuestionChooser(session, start='end')


def test_the_object_readers_answers_follow_the_observer(tiny_synth):
    """Check the open, object and has answers from per-room kinds against the observer's."""
    from dialoc_ros.data.synth.observer import (
        load_scenes, Observer, OBJECT_KINDS, OPEN_TYPE_P, ROOM_TYPES)
    from dialoc_ros.localizer.choose import map_answers, WaypointRooms

    scene = next(iter(load_scenes(tiny_synth).values()))
    nodes = [n for ns in scene.room_nodes.values() for n in ns]
    infos = [scene.rooms[scene.room_of(n)] for n in nodes]
    held = np.array([[any(k == kind for k, _ in info.objects) for kind in OBJECT_KINDS]
                     for info in infos], dtype=float)
    q = 0.02 + 0.96 * held                          # a reader that is nearly always right
    types = np.array([[float(info.room_type == t) for t in ROOM_TYPES] for info in infos])
    where = WaypointRooms(np.ones(len(nodes), int), None, np.full(len(nodes), 4), types, q)
    kinds = ['open', 'object'] + [f'has:{k}' for k in ('sofa', 'bed', 'sink', 'stairs')]
    for qid in kinds:
        bank_q = question(qid)
        rows = map_answers(bank_q, where)
        space = [repr(a) for a in bank_q.answers()]
        assert rows.shape == (len(space), len(nodes)) and np.allclose(rows.sum(0), 1.0)
        said = np.zeros(len(space))
        likely = []
        for j, node in enumerate(nodes):
            for k in range(20):                      # the observer's answers, drawn
                fact, _ = Observer(scene, node, np.random.default_rng([k, j])).answer(
                    bank_q.kind, bank_q.subject)
                said[space.index(repr(fact))] += 1
                likely.append(rows[space.index(repr(fact)), j])
        # What the observer says is far likelier under the model than under uniform answers.
        assert np.mean(likely) > min(2.0 / len(space), 0.8), qid
        # The map cannot tell colours: compare how often each kind (or no, or bare) is said.
        group = [f'{a.kind}:{a.values[0] if a.values else ""}' for a in bank_q.answers()]
        keys = sorted(set(group))
        predicted = np.array([rows.mean(1)[[g == k for g in group]].sum() for k in keys])
        heard = np.array([said[[g == k for g in group]].sum() for k in keys]) / said.sum()
        assert np.abs(predicted - heard).sum() < 0.35, (qid, np.abs(predicted - heard).sum())
    open_rows = map_answers(question('open'), where)
    bare = np.prod(1 - q, axis=1)
    assert open_rows[:len(ROOM_TYPES)].sum(0) == pytest.approx(
        (1 - 0.05) * (OPEN_TYPE_P + (1 - OPEN_TYPE_P) * bare) + 0.05 * len(ROOM_TYPES) /
        len(question('open').answers()))
    assert map_answers(question('open'), WaypointRooms(
        where.doors, None, where.place, None, q)) is None          # no type reader: no model


def test_the_two_turn_plan_is_the_best_pair(chooser, monkeypatch):
    """Check horizon=2 scores a question by its answers' best follow-up, at least one turn's."""
    from dialoc_ros.localizer import choose

    session = chooser.session
    n = len(session.waypoints_xy)
    plan = QuestionChooser(session, chooser.questions, answers='evidence', horizon=2)
    plan.prepare()
    belief = np.random.default_rng(3).dirichlet(np.full(n, 0.5))
    one = plan.scores(belief)
    monkeypatch.setattr(choose, 'PLAN_CENTRES', n)          # every waypoint: the exact plan
    monkeypatch.setattr(choose, 'PLAN_MIN_P', 0.0)
    two = plan.planned_gains(belief, one, range(len(one)))
    r, w = plan.answer_model, plan._within
    ends = list(plan.starts[1:]) + [len(r)]
    now = (belief @ w).max()
    for i, (s, t) in enumerate(zip(plan.starts, ends)):
        if i not in np.argsort(-one, kind='stable')[:choose.PLAN_CANDIDATES]:
            assert two[i] == one[i]
            continue
        value = 0.0
        for a in range(s, t):
            follow = [sum(float(((r[a] * r[b] * belief) @ w).max()) for b in range(s2, t2))
                      for j, (s2, t2) in enumerate(zip(plan.starts, ends)) if j != i]
            value += max(follow)
        assert two[i] == pytest.approx(value - now)
        assert two[i] >= one[i] - 1e-12                  # a second answer never loses mass
    monkeypatch.undo()
    fast = plan.planned_gains(belief, one, range(len(one)))
    assert np.all(fast >= one - 1e-12)                   # the best pose is among the centres
    with pytest.raises(ValueError, match='horizon must be 1 or 2'):
        QuestionChooser(session, horizon=3)
    with pytest.raises(ValueError, match='horizon 2 plans with the acc5'):
        QuestionChooser(session, criterion='entropy', horizon=2)
