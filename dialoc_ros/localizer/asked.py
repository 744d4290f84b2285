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
Which bank questions a dialog has asked or answered, and the next question worth asking.

A turn's Locator lines are matched against the bank (:func:`match_question`: the wording, then
each sentence of it, then the question's intent by its words); a matched question is asked, and
answered when the turn has an Observer line. A turn with no Locator question answers the
question last suggested (the operator typed the answer alone), or, with none suggested, the
open "what do you see?" (the observer described the place unprompted). What the Observer's words
tell already answers its question too (:func:`answered_by`: "two doors", "a window", "the
kitchen", "a sofa", "in the corner"), asked or not. The chooser then never proposes one of those
again, and proposes nothing when no question left is expected to gain at least
:data:`MIN_GAIN`. No torch, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import re
from typing import TYPE_CHECKING

from dialoc_ros.localizer.questions import bank, match_question, Question

if TYPE_CHECKING:
    from dialoc_ros.localizer.choose import QuestionChooser, Suggestion

# A question expected to gain less than this (a hundredth of a nat, or of the belief mass
# within 5 m) is not worth a caller's turn: none is suggested.
MIN_GAIN = 0.01
OPEN = 'open'
_SENTENCE = re.compile(r'(?<=[.?!])\s+')
_SPEAKER = re.compile(r'^\s*(locator|observer)\s*:\s*', re.IGNORECASE)
# A question's intent by its words, for wordings the bank does not hold (first match wins).
_INTENTS = (('window', re.compile(r'\bwindows?\b')),
            ('position', re.compile(r'\bcorner\b|\bmiddle\b|where in the room')),
            ('doors', re.compile(r'how many (doors|doorways|ways out|exits)')),
            ('through', re.compile(r'through the door|other side of the door')),
            ('on', re.compile(r'under (you|your feet)|standing on')),
            ('near', re.compile(r'next to you|closest to you|beside you')),
            ('type', re.compile(r'(what|which|kind of|type of) room|room (is it|are you in)')),
            (OPEN, re.compile(r'what (do|can) you see|describe|around you|surroundings')))


# What an Observer's words answer without being asked (first the question, then its pattern).
_COUNTED_DOORS = re.compile(r'\b(no|one|two|three|four|five|six|a single|single|several|many|'
                            r'only one|\d+)\s+(?:\w+\s+)?(doors?|doorways?|exits?|ways out)\b')
_SAID = (('window', re.compile(r'\bwindows?\b')), ('doors', _COUNTED_DOORS),
         ('position', re.compile(r'\bcorner\b|\bmiddle\b|\bcent(?:er|re) of the room\b')))


def answered_by(observer: str) -> list[str]:
    """
    Return the bank questions an Observer's words answer already (ids, the bank's order).

    A window said (there or not), a count of doors, a corner or the middle, a room type of the
    type question's answers, a kind of furniture the bank asks about ("has:sofa").
    """
    text = _SPEAKER.sub('', observer).lower()
    said = {qid for qid, pattern in _SAID if pattern.search(text)}
    for q in bank():
        if q.qid == 'type':
            if any(re.search(rf'\b{re.escape(a.values[0])}s?\b', text) for a in q.answers()):
                said.add('type')
        elif q.kind == 'has' and re.search(rf'\b{re.escape(q.qid[4:])}(?:e?s)?\b', text):
            said.add(q.qid)
    return [q.qid for q in bank() if q.qid in said]


def question_of(locator: str) -> Question | None:
    """Return the bank question a Locator message asks, by wording, sentence or intent."""
    text = _SPEAKER.sub('', locator).strip()
    if not text:
        return None
    found = match_question(text)
    if found is not None:
        return found
    sentences = [s for s in _SENTENCE.split(text) if s.strip()]
    for sentence in reversed(sentences):            # the question usually comes last
        found = match_question(sentence)
        if found is not None:
            return found
    lowered = text.lower()
    for kind, pattern in _INTENTS:
        if pattern.search(lowered):
            return next(q for q in bank() if q.qid == kind)
    return None


@dataclass
class DialogQuestions:
    """The bank questions one dialog has asked and answered (ids), turn by turn."""

    asked: list[str] = field(default_factory=list)
    answered: list[str] = field(default_factory=list)

    @property
    def done(self) -> list[str]:
        """Return the questions not to suggest again: asked or answered, in order."""
        return list(dict.fromkeys(self.asked + self.answered))

    def reset(self) -> None:
        """Forget the dialog."""
        self.asked, self.answered = [], []

    def observe(self, turn: str, suggested: str | None = None) -> None:
        """Record one turn (``Locator: ...`` and ``Observer: ...`` lines); ``suggested``: a qid."""
        said = {'locator': [], 'observer': []}
        speaker = 'observer'                      # a line without a prefix: the observer's
        for line in turn.splitlines():
            match = _SPEAKER.match(line)
            if match:
                speaker = match.group(1).lower()
            words = _SPEAKER.sub('', line).strip()
            if words:
                said[speaker].append(words)
        questions = [q for q in map(question_of, said['locator']) if q is not None]
        self.asked += [q.qid for q in questions]
        if not said['observer']:
            return
        if questions:
            self.answered += [q.qid for q in questions]
        elif not said['locator']:
            self.answered.append(suggested or OPEN)
        self.answered += [q for q in answered_by(' '.join(said['observer']))
                          if q not in self.answered]


def next_question(chooser: QuestionChooser, probabilities, done: list[str]
                  ) -> tuple[Suggestion | None, str]:
    """
    Return the chooser's best question not in ``done``, or None and why there is none.

    ``probabilities`` is the session's belief [h, w] (None: before the first turn).
    """
    left = [q for q in chooser.questions if q.qid not in set(done)]
    if not left:
        return None, 'every question has been asked or answered'
    s = chooser.suggest(probabilities, done)
    if s.gain < MIN_GAIN:
        return None, (f'no question is expected to help (the best, {s.question.qid}, gains '
                      f'{s.gain:.4f}, under {MIN_GAIN:g})')
    return s, ''
