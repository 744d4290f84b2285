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
The Locator's question bank for cooperative localization: what the localizer may ask next.

Each :class:`Question` names what it asks (a ``kind`` and a ``subject``, the vocabulary of
:mod:`dialoc_ros.data.synth.observer`, which answers it) and a few wordings; the first
wording of every kind the generator asks is the generator's own, so that a dataset dialog's
questions map onto the bank (:func:`match_question`). Questions that the chooser may propose are
``choosable``: their answers are few enough to enumerate and they can tell waypoints of one
floor apart (the floor question cannot: the map is one floor). No torch, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
import difflib
import functools

from dialoc_ros.data.synth.dialogs import Fact, OPEN_Q, QUESTIONS
from dialoc_ros.data.synth.observer import answer_space, OBJECT_KINDS


@dataclass(frozen=True)
class Question:
    """A bank question: ``qid`` is unique (``kind`` or ``kind:subject``)."""

    qid: str
    kind: str
    subject: str
    wordings: tuple[str, ...]
    choosable: bool = True

    def answers(self) -> list[Fact]:
        """Every answer this question can get (the observer's answer space)."""
        return answer_space(self.kind, self.subject)


_HAS = ('is there {thing} in the room?', 'do you see {thing}? what colour is it?',
        'can you see {thing} anywhere near you?')
_FACING = ('turn to face the {thing}. what is on your left or right?',
           'if you look at the {thing}, what is beside or behind you?',
           'facing the {thing}, what do you have on your sides?')


def _question(kind: str, wordings: tuple[str, ...], subject: str = '',
              choosable: bool = True) -> Question:
    return Question(f'{kind}:{subject}' if subject else kind, kind, subject, wordings, choosable)


@functools.cache
def bank() -> tuple[Question, ...]:
    """Return the whole bank, choosable or not, in a fixed order."""
    q = [
        _question('open', OPEN_Q[:1] + ('what do you see around you?', 'describe your '
                                        'surroundings, please.', 'what can you see from there?')
                  + OPEN_Q[1:]),
        _question('type', QUESTIONS['type'] + ('what type of room is this?',)),
        _question('object', QUESTIONS['object'] + (
            'name one thing in the room and its colour.', 'what else do you see?')),
        _question('window', QUESTIONS['window'] + ('is there a window near you?',)),
        _question('doors', QUESTIONS['doors'] + ('how many ways out of the room are there?',)),
        _question('through', QUESTIONS['through'] + ('what room is the closest door to?',)),
        _question('floor', QUESTIONS['floor'], choosable=False),
        _question('near', QUESTIONS['near'] + ('is anything right next to you?',)),
        _question('on', QUESTIONS['on'] + ('is there a rug or a mat under you?',)),
        _question('position', QUESTIONS['corner'] + ('are you in a corner?',
                                                     'are you in the middle of the room?')),
        _question('facing', QUESTIONS['facing'], choosable=False),
    ]
    for anchor in ('door', 'window'):
        q.append(_question('facing', tuple(w.format(thing=anchor) for w in _FACING), anchor))
    for kind in OBJECT_KINDS:
        thing = f'any {kind}' if kind in ('stairs', 'shelves') else \
            f'{"an" if kind[0] in "aeiou" else "a"} {kind}'
        q.append(_question('has', tuple(w.format(thing=thing) for w in _HAS), kind))
    return tuple(q)


def choosable() -> tuple[Question, ...]:
    """Return the questions the chooser scores."""
    return tuple(q for q in bank() if q.choosable)


def question(qid: str) -> Question:
    """Look up a bank question by its id."""
    for q in bank():
        if q.qid == qid:
            return q
    raise ValueError(f'question {qid!r} is not in the bank (ids: '
                     f'{", ".join(q.qid for q in bank()[:12])}, has:<object>, ...)')


def _normal(text: str) -> str:
    return ' '.join(text.lower().split())


# The generator's questions that ask the observer to walk or that have no bank question of
# their own: a dataset dialog's turn with one of them maps onto the nearest bank question (the
# simulated observer stays where it is).
_ALIASES = {'through': QUESTIONS['hall_door'] + QUESTIONS['move_room'],
            'near': QUESTIONS['move_within']}


@functools.cache
def _by_wording() -> dict[str, Question]:
    out: dict[str, Question] = {}
    for q in bank():
        for w in q.wordings + _ALIASES.get(q.qid, ()):
            out.setdefault(_normal(w), q)
    return out


def match_question(text: str) -> Question | None:
    """
    Map a Locator message onto the bank question it asks, or None.

    Exact wordings first (case and blanks ignored), then the closest wording (the generator
    puts the odd typo into a question).
    """
    text = _normal(text.removeprefix('Locator:'))
    table = _by_wording()
    if text in table:
        return table[text]
    close = difflib.get_close_matches(text, list(table), n=1, cutoff=0.85)
    return table[close[0]] if close else None
