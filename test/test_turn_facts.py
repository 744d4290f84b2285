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

"""A turn's planned facts as a vector (the train.oracle_turn_facts diagnostic's input)."""

from dataclasses import dataclass

from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.way import WayDataset
from dialoc_ros.model.turn_facts import (
    COLOURS, ITEMS, LANDMARKS, OFFSETS, ROOMS, SIDES, SLOTS, TURN_FACT_SIZE, turn_slots,
    turn_vector, TurnFactVectors, TurnFactWriter)
import numpy as np
import pytest
import torch


def _named(slots):
    """Name each slot as (group, index within the group)."""
    starts = sorted((int(OFFSETS[n]), n) for n, _ in SLOTS)
    out = set()
    for s in slots:
        start, name = max(x for x in starts if x[0] <= s)
        out.add((name, s - start))
    return out


def test_every_kind_of_fact_by_hand():
    """Check each fact's slots, two objects' colours kept apart, unknown values dropped."""
    facts = [('type', 'kitchen'), ('object', 'desk', 'grey'), ('object', 'bed', 'red'),
             ('object', 'sofa', ''), ('window', False), ('doors', 7), ('doors', 1),
             ('facing', 'door', 'bed', 2), ('through', 'hallway'), ('corner',), ('floor', 1),
             ('type', 'spaceship'), ('near', 'piano'), ('on', 'rug', 'blue')]
    pair = len(COLOURS)
    assert _named(turn_slots(facts)) == {
        ('type', ROOMS.index('kitchen')), ('through', ROOMS.index('hallway')),
        ('object', ITEMS.index('desk')), ('object', ITEMS.index('bed')),
        ('object', ITEMS.index('sofa')),
        ('object_colour', ITEMS.index('desk') * pair + COLOURS.index('grey')),
        ('object_colour', ITEMS.index('bed') * pair + COLOURS.index('red')),
        ('window', 0), ('doors', 3), ('doors', 0),
        ('facing_anchor', LANDMARKS.index('door')),
        ('facing_other', LANDMARKS.index('bed') * len(SIDES) + SIDES.index(2)),
        ('corner', 0), ('floor', 1), ('near', ITEMS.index('piano')),
        ('on', ITEMS.index('rug') * pair + COLOURS.index('blue'))}
    vector = turn_vector(facts)
    assert vector.shape == (TURN_FACT_SIZE,) and vector.sum() == len(turn_slots(facts))
    assert not turn_vector([]).any()


@dataclass
class _Episode:
    episode_id: str
    num_turns: int


def test_a_batch_keeps_each_episodes_last_turns(tiny_synth):
    """Check the batch vectors: the kept turns are the last ones, padding is zero."""
    facts = BenchmarkFacts(tiny_synth, 'valUnseen')
    episodes = WayDataset(tiny_synth).episodes('valUnseen')
    long = next(i for i, e in enumerate(episodes) if e.num_turns >= 3)
    vectors = TurnFactVectors(facts, episodes)
    whole = vectors.of_episode(episodes[long])
    assert whole.any(1).all()                    # every planned turn says something
    out = vectors(torch.tensor([long, long]), torch.tensor([2, 1]), 3)
    assert out.shape == (2, 3, TURN_FACT_SIZE)
    assert np.array_equal(out[0, :2].numpy(), whole[-2:])
    assert np.array_equal(out[1, 0].numpy(), whole[-1]) and not out[1, 1:].any()
    wrong = TurnFactVectors(facts, [_Episode(episodes[long].episode_id, 9)])
    with pytest.raises(ValueError, match='9 dialog turns'):
        wrong(torch.tensor([0]), torch.tensor([1]), 1)
    with pytest.raises(ValueError, match='no facts'):
        TurnFactVectors(facts, [_Episode('nope', 1)])(torch.tensor([0]), torch.tensor([1]), 1)


def test_the_writer_starts_at_zero():
    """Check a new writer adds nothing, and that its addition reaches every token of a turn."""
    writer = TurnFactWriter(8)
    vectors = torch.ones(2, 3, TURN_FACT_SIZE)
    assert writer(vectors).shape == (2, 3, 1, 8) and not writer(vectors).any()
    torch.nn.init.normal_(writer.linear.weight)
    assert writer(vectors).abs().sum() > 0


def test_the_writers_rate_must_be_positive():
    """Check train.turn_facts_lr_scale is refused at 0, in one line naming it."""
    from dialoc_ros.model.config import override, preset

    with pytest.raises(ValueError, match='train.turn_facts_lr_scale must be above 0'):
        override(preset('test'), ['train.turn_facts_lr_scale=0'])
