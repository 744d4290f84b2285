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
Phrase banks written by independent authors, and the ways of speaking that vary a turn.

A phrase bank (``dialoc_ros/data/phrasebanks/<name>.json``) words the planner's facts its own
way: templates per fact kind in a spoken and a written register, the Locator's questions, room
and furniture words, side phrases, fillers and content-free rambling. Each was written from a
brief alone, by an author who saw neither the project's templates nor the other banks, so a
model trained on some banks and scored on another meets wording nobody tuned it to.
``dialoc synth --wording template,bank1,...`` picks one wording per episode ('template' is the
generator's own, ``dialogs.word_turn``).

A way of speaking (``--speech-share S``: that share of turns gets one) varies a worded answer
without changing what it says: rambling sentences around it, a terse answer of the facts' key
words only, several typos, or its facts in another order.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import json
from pathlib import Path
import re
from typing import Any

from dialoc_ros.data.synth.dialogs import (
    Fact, FAMILY_ROOM_WORDS, ITEM_WORDS, ROOM_WORDS, room_words, Turn, word_turn)
import numpy as np

BANK_DIR = Path(__file__).resolve().parents[1] / 'phrasebanks'
TEMPLATE = 'template'          # the generator's own wording (dialogs.word_turn)
FACT_KEYS = ('type', 'object', 'window_yes', 'window_no', 'doors', 'through', 'floor_up',
             'floor_down', 'near', 'on', 'facing', 'corner', 'middle', 'hall_door',
             'moved_room', 'moved_within')
# Each fact kind's placeholders: the ones it may use, and those it must (any one of ``any``,
# all of ``all``).
PLACEHOLDERS: dict[str, tuple[frozenset, frozenset, frozenset]] = {
    'type': (frozenset({'room', 'a_room'}), frozenset({'room', 'a_room'}), frozenset()),
    'object': (frozenset({'thing', 'a_thing'}), frozenset({'thing', 'a_thing'}), frozenset()),
    'through': (frozenset({'room', 'a_room'}), frozenset({'room', 'a_room'}), frozenset()),
    'hall_door': (frozenset({'room', 'a_room'}), frozenset({'room', 'a_room'}), frozenset()),
    'on': (frozenset({'thing', 'a_thing'}), frozenset({'thing', 'a_thing'}), frozenset()),
    'near': (frozenset({'thing'}), frozenset({'thing'}), frozenset()),
    'doors': (frozenset({'n', 'doors'}), frozenset(), frozenset({'n', 'doors'})),
    'facing': (frozenset({'anchor', 'other', 'side'}), frozenset(),
               frozenset({'anchor', 'other', 'side'})),
}
QUESTION_KEYS = ('open', 'type', 'object', 'window', 'doors', 'through', 'floor', 'near', 'on',
                 'facing', 'position', 'hall_door', 'move_room', 'move_within', 'closing')
SIDE_KEYS = ('ahead', 'right', 'behind', 'left')          # the order of dialogs.SIDES
SPEECH = ('ramble', 'short', 'typos', 'reorder')
_FIELD = re.compile(r'\{([a-z_]*)\}')
_BANKS: dict[str, 'PhraseBank'] = {}


class BankError(ValueError):
    """A phrase bank that cannot be used: the message names the file and the fault."""


@dataclass(frozen=True)
class PhraseBank:
    """One author's words for every fact, question and room."""

    name: str
    author: str
    room_words: dict[str, tuple[str, ...]]
    item_words: dict[str, tuple[str, ...]]
    sides: tuple[tuple[str, ...], ...]
    facts: dict[str, dict[str, tuple[str, ...]]]
    questions: dict[str, tuple[str, ...]]
    fillers: tuple[str, ...]
    ramble: tuple[str, ...]


def bank_names() -> list[str]:
    """Return the names of the bundled phrase banks."""
    return sorted(p.stem for p in BANK_DIR.glob('*.json'))


def wording_names(text: str) -> tuple[str, ...]:
    """Parse ``--wording`` ('template' and bank names, commas between); BankError if unknown."""
    names = tuple(n.strip() for n in text.split(',') if n.strip())
    known = [TEMPLATE] + bank_names()
    bad = [n for n in names if n not in known and not n.endswith('.json')]
    if not names or bad:
        raise BankError(f'--wording {text!r}: {", ".join(bad) or "empty"} is not a wording '
                        f'(expected some of {", ".join(known)}, or a bank file ending .json)')
    for n in names:
        if n != TEMPLATE:
            load_bank(n)
    return names


def load_bank(name: str) -> PhraseBank:
    """Load a bundled bank by name or a bank file by path (checked; cached per process)."""
    if name not in _BANKS:
        path = Path(name) if name.endswith('.json') else BANK_DIR / f'{name}.json'
        try:
            raw = json.loads(path.read_text(encoding='utf-8'))
        except (OSError, ValueError) as e:
            raise BankError(f'phrase bank {path}: not readable as JSON ({e})') from None
        _BANKS[name] = _checked(path, raw)
    return _BANKS[name]


def _strings(path: Path, where: str, value: Any, least: int) -> tuple[str, ...]:
    if not isinstance(value, list) or len(value) < least or \
            not all(isinstance(v, str) and v.strip() for v in value):
        raise BankError(f'phrase bank {path}: {where} must be a list of at least {least} '
                        f'non-empty strings')
    return tuple(value)


def _checked(path: Path, raw: Any) -> PhraseBank:
    """Return the bank in ``raw`` after checking every section and placeholder."""
    if not isinstance(raw, dict):
        raise BankError(f'phrase bank {path}: expected a JSON object')
    missing = [k for k in ('author', 'room_words', 'item_words', 'sides', 'facts', 'questions',
                           'fillers', 'ramble') if k not in raw]
    if missing:
        raise BankError(f'phrase bank {path}: missing {", ".join(missing)}')
    rooms = {}
    for room in list(ROOM_WORDS) + list(FAMILY_ROOM_WORDS):
        rooms[room] = _strings(path, f'room_words[{room!r}]', raw['room_words'].get(room), 1)
    items = {k: _strings(path, f'item_words[{k!r}]', raw['item_words'].get(k), 1)
             for k in ITEM_WORDS}
    sides = tuple(_strings(path, f'sides[{k!r}]', raw['sides'].get(k), 1) for k in SIDE_KEYS)
    facts = {}
    for key in FACT_KEYS:
        entry = raw['facts'].get(key)
        if not isinstance(entry, dict):
            raise BankError(f'phrase bank {path}: facts[{key!r}] must have spoken and written')
        facts[key] = {reg: _strings(path, f'facts[{key!r}][{reg!r}]', entry.get(reg), 1)
                      for reg in ('spoken', 'written')}
        allowed, any_of, all_of = PLACEHOLDERS.get(key, (frozenset(),) * 3)
        for reg, templates in facts[key].items():
            for t in templates:
                used = _FIELD.findall(t)
                wrong = sorted(set(used) - allowed)
                twice = sorted({u for u in used if used.count(u) > 1})
                if wrong or twice or (any_of and not any_of & set(used)) or \
                        not all_of <= set(used) or '{' in _FIELD.sub('', t):
                    raise BankError(f'phrase bank {path}: facts[{key!r}][{reg!r}] {t!r} has '
                                    f'placeholders {used}; {key} takes '
                                    f'{sorted(allowed) or "none"}')
    questions = {k: _strings(path, f'questions[{k!r}]', raw['questions'].get(k), 1)
                 for k in QUESTION_KEYS}
    return PhraseBank(path.stem, str(raw['author']), rooms, items, sides, facts, questions,
                      _strings(path, 'fillers', raw['fillers'], 1),
                      _strings(path, 'ramble', raw['ramble'], 1))


# -- wording with a bank ------------------------------------------------------------------

def _c(rng: np.random.Generator, options) -> str:
    return options[int(rng.integers(len(options)))]


def _a(phrase: str, kind: str = '') -> str:
    """Return ``phrase`` with its indefinite article ('some' for stairs and shelves)."""
    if kind in ('stairs', 'shelves'):
        return f'some {phrase}'
    return f'{"an" if phrase[0] in "aeio" or phrase.startswith(("un", "up")) else "a"} {phrase}'


def _fill(template: str, values: dict[str, str]) -> str:
    return _FIELD.sub(lambda m: values[m.group(1)], template)


def _room(bank: PhraseBank | None, rng: np.random.Generator, room_type: str) -> dict[str, str]:
    """Return a word for ``room_type`` (the bank's, else the generator's), bare and with 'a'."""
    word = _c(rng, (bank.room_words.get(room_type) if bank else None) or room_words(room_type))
    return {'room': word, 'a_room': _a(word)}


def _thing(bank: PhraseBank | None, rng: np.random.Generator, kind: str,
           colour: str = '') -> str:
    """Return a word for furniture ``kind`` (the bank's, else the generator's), coloured."""
    if kind in ('door', 'window'):
        return kind
    word = _c(rng, (bank.item_words.get(kind) if bank else None) or ITEM_WORDS.get(kind, (kind,)))
    return f'{colour} {word}' if colour else word


def bank_fact(rng: np.random.Generator, bank: PhraseBank, fact: Fact, written: bool) -> str:
    """Word one fact with ``bank``, in the written or the spoken register."""
    k, v = fact.kind, fact.values
    values: dict[str, str] = {}
    key = k
    if k in ('type', 'through', 'hall_door'):
        values = _room(bank, rng, v[0])
    elif k in ('object', 'on'):
        thing = _thing(bank, rng, v[0], v[1])
        values = {'thing': thing, 'a_thing': _a(thing, v[0])}
    elif k == 'near':
        values = {'thing': _thing(bank, rng, v[0])}
    elif k == 'window':
        key = 'window_yes' if v[0] else 'window_no'
    elif k == 'doors':
        n = v[0]
        values = {'n': {1: 'one', 2: 'two', 3: 'three', 4: 'four'}.get(n, str(n)),
                  'doors': 'door' if n == 1 else 'doors'}
    elif k == 'floor':
        key = 'floor_up' if v[0] > 0 else 'floor_down'
    elif k == 'facing':
        values = {'anchor': 'the ' + _thing(bank, rng, v[0]),
                  'other': 'the ' + _thing(bank, rng, v[1]), 'side': _c(rng, bank.sides[v[2]])}
    elif k not in ('corner', 'middle'):
        raise ValueError(f'no wording for {fact}')
    return _fill(_c(rng, bank.facts[key]['written' if written else 'spoken']), values)


def bank_question(rng: np.random.Generator, bank: PhraseBank, intent: str, first: bool) -> str:
    """Return the Locator's question before a turn of ``intent``."""
    if first:
        return _c(rng, bank.questions['open'])
    key = 'position' if intent in ('corner', 'middle') else intent
    return _c(rng, bank.questions.get(key) or bank.questions['object'])


def bank_turn(rng: np.random.Generator, bank: PhraseBank, turn: Turn, first: bool,
              written: bool) -> tuple[str, str]:
    """Word a planned turn with ``bank`` as its (locator, observer) messages."""
    question = bank_question(rng, bank, turn.intent, first)
    clauses = [bank_fact(rng, bank, f, written) for f in turn.facts]
    if turn.moved:
        move = 'moved_room' if turn.moved == 'room' else 'moved_within'
        clauses.insert(0, _c(rng, bank.facts[move]['written' if written else 'spoken']))
    if written:
        answer = ' '.join(_sentence(c) for c in clauses)
    else:
        answer = ', '.join(clauses)
        if rng.random() < 0.3:
            answer = _c(rng, bank.fillers) + answer
    return question, answer


def _sentence(clause: str) -> str:
    clause = clause[0].upper() + clause[1:]
    return clause if clause[-1] in '.!?' else clause + '.'


# -- ways of speaking ---------------------------------------------------------------------

_SHORT = {'window': lambda v: 'window' if v[0] else 'no window',
          'floor': lambda v: 'upstairs' if v[0] > 0 else 'downstairs',
          'corner': lambda v: 'corner', 'middle': lambda v: 'middle of the room'}


def short_answer(rng: np.random.Generator, turn: Turn, bank: PhraseBank | None) -> str:
    """Word a turn as its facts' key words only ('kitchen. red sofa. 2 doors')."""
    words = []
    for f in turn.facts:
        k, v = f.kind, f.values
        if k in _SHORT:
            words.append(_SHORT[k](v))
        elif k in ('type', 'through', 'hall_door'):
            room = _room(bank, rng, v[0])['room']
            words.append(room if k == 'type' else
                         f'{room} next door' if k == 'through' else f'by the {room} door')
        elif k in ('object', 'on', 'near'):
            thing = _thing(bank, rng, v[0], v[1] if k != 'near' else '')
            words.append(thing if k == 'object' else f'on {thing}' if k == 'on' else
                         f'by the {thing}')
        elif k == 'doors':
            words.append(f'{v[0]} door' + ('' if v[0] == 1 else 's'))
        elif k == 'facing':
            side = SIDE_KEYS[v[2]]
            words.append(f'facing {_thing(bank, rng, v[0])}, {_thing(bank, rng, v[1])} {side}')
    return '. '.join(words)


def typos(rng: np.random.Generator, text: str, count: int) -> str:
    """Make ``count`` typos in ``text``: letters swapped, dropped, doubled or a neighbour's."""
    chars = list(text)
    letters = [i for i, c in enumerate(chars) if c.isalpha()]
    for _ in range(count):
        if len(letters) < 4:
            break
        i = letters[int(rng.integers(1, len(letters) - 1))]
        kind = int(rng.integers(4))
        if kind == 0 and i + 1 < len(chars) and chars[i + 1].isalpha():
            chars[i], chars[i + 1] = chars[i + 1], chars[i]
        elif kind == 1:
            chars[i] = ''
        elif kind == 2:
            chars[i] = chars[i] * 2
        else:
            row = 'qwertyuiopasdfghjklzxcvbnm'
            j = row.find(chars[i].lower())
            if j >= 0:
                chars[i] = row[max(0, j - 1) if rng.random() < 0.5 else min(len(row) - 1, j + 1)]
    return ''.join(chars)


def speak(rng: np.random.Generator, way: str, turn: Turn, answer: str,
          bank: PhraseBank | None) -> str:
    """Return ``answer`` said ``way`` ('ramble', 'short' or 'typos'); what it says is unchanged."""
    if way == 'ramble':
        ramble = bank.ramble if bank else _RAMBLE
        before = ' '.join(_c(rng, ramble) for _ in range(int(rng.integers(0, 3))))
        after = _c(rng, ramble) if rng.random() < 0.6 or not before else ''
        return ' '.join(p for p in (before, answer, after) if p)
    if way == 'short':
        move = {'room': 'went through the door', 'within': 'moved'}.get(turn.moved)
        short = short_answer(rng, turn, bank)
        return f'{move}. {short}' if move else short
    if way == 'typos':
        return typos(rng, answer, int(rng.integers(1, 2 + min(3, len(answer) // 30))))
    return answer


def say_turn(rng: np.random.Generator, bank: PhraseBank | None, speech_share: float,
             turn: Turn, first: bool, written: bool) -> tuple[str, str]:
    """
    Word a turn with ``bank`` (None: the generator's own words), sometimes in a way of speaking.

    With ``speech_share`` 0 and no bank this is ``dialogs.word_turn`` exactly, draw for draw.
    'reorder' words the turn's facts in a random order (a move is still said first).
    """
    way = ''
    if speech_share and rng.random() < speech_share:
        way = SPEECH[int(rng.integers(len(SPEECH)))]
        if way == 'reorder':
            turn = replace(turn, facts=[turn.facts[int(i)]
                                        for i in rng.permutation(len(turn.facts))])
    question, answer = bank_turn(rng, bank, turn, first, written) if bank is not None else \
        word_turn(rng, turn, first, written)
    return question, speak(rng, way, turn, answer, bank) if way else answer


# Content-free sentences for the generator's own wording when it rambles (the banks have theirs).
_RAMBLE = ('sorry, i am really nervous.', 'please hurry.', 'i do not know how i got here.',
           'can you hear me ok?', 'this is so stressful.', 'ok, give me a second.',
           'i hope this makes sense.', 'i am trying to stay calm.')
