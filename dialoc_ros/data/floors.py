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
One belief over every floor of a building: floor words in a turn and the floor's log mass.

Floors are comparable through the Bayes filter: the model's belief on floor f after turn t is
B_t = motion(B_{t-1}) + E_t, and the turn's evidence for the floor itself is its marginal
likelihood, the predicted belief's mass times the evidence summed over the floor's cells:
``log Z_f,t = logsumexp(B_t) - logsumexp(B_t - E_t)`` (B_0 is flat, so the first turn compares the
mean evidence of each floor). Each floor's log mass is the sum of its turns' log Z plus the log
likelihood of the floor words the turn has (:func:`floor_log_likelihood`), and the belief over
(floor, cell) is softmax over floors of the log mass times each floor's own normalised belief.
The per-floor belief alone cannot carry this: the motion step re-centres it every turn, which
drops its level. This module holds the floors' mass and the words (no torch); the model layer
computes log Z (:func:`dialoc_ros.model.floors.turn_log_evidence`), the localizer and
evaluation apply it.

Floors are named by their level: 0 is the ground floor, 1 the one above it, -1 a basement.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import re
from typing import Sequence

import numpy as np

# Likelihood of a floor the words rule out, against 1 for the floors they allow: not zero, so
# that a misread word, or an observer who is wrong, can be outvoted by the map.
RULED_OUT_LIKELIHOOD = 0.05
FLOOR_SELECTIONS = ('given', 'all')
# How the floor is picked when it is unknown: the likeliest floor, or jointly with the waypoint.
FLOOR_PICKS = ('likeliest', 'joint')
DEFAULT_FLOOR_PICK = 'likeliest'

_ORDINALS = {'first': 1, '1st': 1, 'second': 2, '2nd': 2, 'third': 3, '3rd': 3, 'fourth': 4,
             '4th': 4, 'fifth': 5, '5th': 5}
_NUMBERS = {'zero': 0, 'one': 1, 'two': 2, 'three': 3, 'four': 4, 'five': 5}
_SPEAKER = re.compile(r'^\s*(locator|observer)\s*:\s*', re.IGNORECASE)
_NEGATED = re.compile(r"\b(not|n't|no longer)\s+(on\s+the\s+|in\s+the\s+)?$")
# (pattern, kind): kind is one of the branches of floor_mentions.
_PATTERNS = [
    (re.compile(r'\b(ground|main|entrance|street)[ -](floor|level)\b'), 'ground'),
    (re.compile(r'\b(bottom|lowest)\s+(floor|level)\b'), 'bottom'),
    (re.compile(r'\b(top|highest)\s+(floor|level)\b'), 'top'),
    (re.compile(r'\b(basement|cellar)\b'), 'basement'),
    (re.compile(r'\bupstairs\b|\b(upper|higher)\s+(floor|level|storey|story)\b'), 'upper'),
    (re.compile(r'\bdownstairs\b|\b(lower)\s+(floor|level|storey|story)\b'), 'lower'),
    (re.compile(r'\b(first|1st|second|2nd|third|3rd|fourth|4th|fifth|5th)\s+'
                r'(floor|level|storey|story)\b'), 'ordinal'),
    (re.compile(r'\b(floor|level)\s+(-?\d+|zero|one|two|three|four|five)\b'), 'level'),
]


def observer_text(turn: str) -> str:
    """Return what the observer says in ``turn`` (the whole text when it has no speakers)."""
    lines = turn.splitlines()
    if not any(_SPEAKER.match(line) for line in lines):
        return turn
    said, speaker = [], ''
    for line in lines:
        m = _SPEAKER.match(line)
        if m:
            speaker, line = m.group(1).lower(), line[m.end():]
        if speaker == 'observer':
            said.append(line)
    return '\n'.join(said)


def floor_mentions(turn: str, levels: Sequence[int]) -> set[int] | None:
    """
    Return the levels among ``levels`` that the observer's floor words in ``turn`` allow.

    None when the turn says nothing about the floor (or only what ``levels`` cannot have,
    such as a basement in a building without one). A numbered floor ("first floor", "level 2")
    allows two levels, n and n - 1, since British usage counts from the ground floor as 0 and
    American usage from 1; "upstairs" allows every level above the lowest, "downstairs" every
    level below the top. Negated words ("not upstairs") allow the other levels.
    """
    text = observer_text(turn).lower()
    have = sorted({int(v) for v in levels})
    if len(have) < 2:
        return None
    ground = 0 if 0 in have else have[0]
    allowed: set[int] | None = None
    for pattern, kind in _PATTERNS:
        for m in pattern.finditer(text):
            if kind == 'ground':
                got = {ground}
            elif kind == 'bottom':
                got = {have[0]}
            elif kind == 'top':
                got = {have[-1]}
            elif kind == 'basement':
                got = {v for v in have if v < 0}
            elif kind == 'upper':
                got = {v for v in have if v > ground}
            elif kind == 'lower':
                got = {v for v in have if v < have[-1]}
            elif kind == 'ordinal':
                n = _ORDINALS[m.group(1)]
                got = {ground + n - 1, ground + n}
            else:
                word = m.group(2)
                n = _NUMBERS[word] if word in _NUMBERS else int(word)
                got = {ground + n - 1, ground + n} if n > 0 else {ground + n}
            if _NEGATED.search(text[:m.start()]):
                got = set(have) - got
            got &= set(have)
            if got:
                allowed = got if allowed is None else (allowed & got or allowed)
    return allowed if allowed and allowed != set(have) else None


def floor_log_likelihood(turn: str, levels: Sequence[int],
                         ruled_out: float = RULED_OUT_LIKELIHOOD) -> np.ndarray:
    """Log likelihood of each of ``levels`` given the floor words of ``turn`` (zeros if none)."""
    allowed = floor_mentions(turn, levels)
    out = np.zeros(len(levels))
    if allowed is not None:
        out[[v not in allowed for v in levels]] = math.log(ruled_out)
    return out


@dataclass
class FloorMass:
    """The log mass of each floor of one building over a dialog, and the floor it picks."""

    levels: list[int]
    log_mass: np.ndarray = field(init=False)
    named: bool = field(init=False, default=False)     # some turn's words named the floor

    def __post_init__(self) -> None:
        if not self.levels:
            raise ValueError('a building needs at least one floor')
        if len(set(self.levels)) != len(self.levels):
            raise ValueError(f'floor levels {self.levels} repeat a level')
        self.reset()

    def reset(self) -> None:
        """Forget the dialog: every floor equally likely."""
        self.log_mass = np.zeros(len(self.levels))
        self.named = False

    def add_turn(self, log_evidence: Sequence[float], turn: str = '') -> np.ndarray:
        """
        Add one turn: each floor's log marginal likelihood and the turn's floor words.

        Returns the floors' probabilities after it. A floor whose evidence is not finite
        (its map gave nothing) keeps its mass.
        """
        e = np.asarray(log_evidence, dtype=np.float64)
        if e.shape != (len(self.levels),):
            raise ValueError(f'log evidence of shape {e.shape}: expected one value for each of '
                             f'the {len(self.levels)} floors')
        e = np.where(np.isfinite(e), e, 0.0)
        words = floor_log_likelihood(turn, self.levels) if turn else np.zeros(len(self.levels))
        self.named = self.named or bool(words.any())
        self.log_mass = self.log_mass + e + words
        self.log_mass -= self.log_mass.max()       # only differences matter; keep it bounded
        return self.probabilities

    @property
    def probabilities(self) -> np.ndarray:
        """Each floor's share of the belief (sums to 1)."""
        p = np.exp(self.log_mass - self.log_mass.max())
        return p / p.sum()

    @property
    def picked(self) -> int:
        """Index (into ``levels``) of the most probable floor; ties go to the lower index."""
        return int(np.argmax(self.log_mass))


def weigh_shares(shares: Sequence[float], log_worth: Sequence[float]) -> np.ndarray:
    """Return the floors' shares each times e^``log_worth`` (another opinion's), renormalised."""
    w = np.asarray(log_worth, dtype=np.float64)
    p = np.asarray(shares, dtype=np.float64) * np.exp(w - w.max())
    return p / p.sum()


def check_floor_pick(pick: str) -> str:
    """Return ``pick`` if it is one of :data:`FLOOR_PICKS`; else a ValueError in one line."""
    if pick not in FLOOR_PICKS:
        raise ValueError(f'floor pick {pick!r}: expected one of {", ".join(FLOOR_PICKS)}')
    return pick


def pick_floor(shares: Sequence[float], scores: Sequence[float], pick: str) -> int:
    """
    Return the index of the floor to answer on, by ``pick`` (one of :data:`FLOOR_PICKS`).

    'likeliest' takes the floor of the largest share; 'joint' the largest share times the
    floor's score (for the acc5 decode, the belief within 5 m of its best waypoint, so that
    the product is the expected Acc@5 of answering there). Ties go to the lower index.
    """
    p = np.asarray(shares, dtype=np.float64)
    if check_floor_pick(pick) == 'joint':
        p = p * np.asarray(scores, dtype=np.float64)
    return int(np.argmax(p))
