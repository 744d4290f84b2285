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

"""Tests for the phrase banks and the ways of speaking (data.synth.banks)."""

from dataclasses import replace
import json

from dialoc_ros.cli import main
from dialoc_ros.data.synth.banks import (
    BANK_DIR, bank_fact, bank_names, BankError, load_bank, say_turn, speak, SPEECH, typos,
    wording_names)
from dialoc_ros.data.synth.dialogs import (
    Fact, FAMILY_ROOM_WORDS, ITEM_WORDS, ROOM_WORDS, Turn, word_turn)
from dialoc_ros.data.synth.generate import generate, PRESETS
import numpy as np
import pytest

TINY = PRESETS['tiny']


def test_the_bundled_banks_load_and_cover_every_fact():
    """Check the three authors' banks pass the checks and word every fact with its words."""
    assert bank_names() == ['bank1', 'bank2', 'bank3']
    rng = np.random.default_rng(0)
    for name in bank_names():
        bank = load_bank(name)
        assert bank.author == name and len(bank.ramble) >= 25
        for room in list(ROOM_WORDS) + list(FAMILY_ROOM_WORDS):
            for _ in range(4):
                text = bank_fact(rng, bank, Fact('type', (room,)), bool(rng.random() < 0.5))
                assert any(w in text for w in bank.room_words[room]), (name, room, text)
        for kind in ITEM_WORDS:
            text = bank_fact(rng, bank, Fact('object', (kind, 'red')), False)
            assert 'red' in text and any(w in text for w in bank.item_words[kind]), text
            assert '{' not in text
        text = bank_fact(rng, bank, Fact('facing', ('door', 'sofa', 1)), True)
        assert 'the door' in text and any(s in text for s in bank.sides[1]), text
        text = bank_fact(rng, bank, Fact('doors', (2,)), False)
        assert 'two' in text and 'doors' in text, text


def test_a_bad_bank_names_the_file_and_the_template(tmp_path):
    """Check a misspelt placeholder, a missing section or bad JSON is one line with the file."""
    bad = json.loads((BANK_DIR / 'bank1.json').read_text())
    bad['facts']['near']['spoken'][0] = 'next to the {thnig}'
    path = tmp_path / 'typo.json'
    path.write_text(json.dumps(bad))
    with pytest.raises(BankError, match=r"typo.json: facts\['near'\]\['spoken'\] "
                                        r"'next to the \{thnig\}' has placeholders"):
        load_bank(str(path))
    del bad['ramble']
    (tmp_path / 'short.json').write_text(json.dumps(bad))
    with pytest.raises(BankError, match='short.json: missing ramble'):
        load_bank(str(tmp_path / 'short.json'))
    (tmp_path / 'broken.json').write_text('{"author": ')
    with pytest.raises(BankError, match='broken.json: not readable as JSON'):
        load_bank(str(tmp_path / 'broken.json'))
    with pytest.raises(BankError, match="--wording 'template,bank9': bank9 is not a wording"):
        wording_names('template,bank9')


def test_wording_changes_the_words_not_the_episodes(tmp_path):
    """Check one seed plans the same episodes in every wording, and the default is as before."""
    plain = generate(tmp_path / 'plain', 4, TINY, progress=False)
    banked = generate(tmp_path / 'banked', 4, replace(TINY, wording=('bank1', 'bank2'),
                                                      speech_share=0.5), progress=False)
    assert 'wording' not in plain['config']
    assert tuple(banked['config']['wording']) == ('bank1', 'bank2')
    for split in ('train', 'valUnseen'):
        a = json.loads((tmp_path / 'plain/way_splits' / f'{split}_data.json').read_text())
        b = json.loads((tmp_path / 'banked/way_splits' / f'{split}_data.json').read_text())
        assert [r['finalLocation'] for r in a] == [r['finalLocation'] for r in b]
        assert [len(r['dialogArray']) for r in a] == [len(r['dialogArray']) for r in b]
        assert sum(r['dialogArray'] != s['dialogArray'] for r, s in zip(a, b)) == len(a)
        assert (tmp_path / 'plain/facts' / f'{split}_facts.json').read_bytes() == \
            (tmp_path / 'banked/facts' / f'{split}_facts.json').read_bytes()
    again = generate(tmp_path / 'again', 4, TINY, progress=False)
    assert again['config'] == plain['config']
    assert (tmp_path / 'again/way_splits/train_data.json').read_bytes() == \
        (tmp_path / 'plain/way_splits/train_data.json').read_bytes()


def test_ways_of_speaking_keep_what_is_said():
    """Check reorder keeps the clauses, short keeps the key words, typos and rambling add none."""
    bank = load_bank('bank3')
    turn = Turn('type', [Fact('type', ('kitchen',)), Fact('object', ('fridge', 'white')),
                         Fact('doors', (2,))], [0])
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(60):
        question, answer = say_turn(rng, bank, 1.0, turn, False, False)
        assert question and answer
        seen.add(answer)
    assert len(seen) > 30
    short = speak(np.random.default_rng(1), 'short', turn, 'unused', None)
    assert short.startswith('kitchen') and 'white' in short and '2 doors' in short
    rambled = speak(np.random.default_rng(2), 'ramble', turn, 'i am in a kitchen', bank)
    assert 'i am in a kitchen' in rambled and len(rambled) > len('i am in a kitchen')
    assert any(r in rambled for r in bank.ramble)
    text = 'there is a white refrigerator and two doors in the kitchen'
    wrong = typos(np.random.default_rng(5), text, 3)
    assert wrong != text and abs(len(wrong) - len(text)) <= 3
    assert set(SPEECH) == {'ramble', 'short', 'typos', 'reorder'}
    # With no bank and no share, a turn is the generator's own wording, draw for draw.
    assert say_turn(np.random.default_rng(9), None, 0.0, turn, True, False) == \
        word_turn(np.random.default_rng(9), turn, True, False)


def test_synth_cli_takes_a_wording_and_names_a_bad_one(tmp_path, capsys):
    """Check ``dialoc synth --wording`` writes a worded root and a bad name is one line."""
    assert main(['synth', '--out', str(tmp_path / 'w'), '--seed', '2', '--preset', 'tiny',
                 '--wording', 'bank2', '--speech-share', '0.2', '--quiet']) == 0
    summary = json.loads((tmp_path / 'w/summary.json').read_text())
    assert summary['config']['wording'] == ['bank2'] and summary['config']['speech_share'] == 0.2
    capsys.readouterr()
    assert main(['synth', '--out', str(tmp_path / 'x'), '--seed', '2', '--preset', 'tiny',
                 '--wording', 'nobody', '--quiet']) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'nobody is not a wording' in err
