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
Choosing the next question: the bank question whose answer should narrow the belief most.

How answers are predicted. When a map is set, the model reads every answer of every choosable
question alone, from its initial state: ``heatmap(step(V, initial_state(V), "Locator: q /
Observer: a"))`` is that answer's evidence map E_a(x) over the waypoints x. For a model that
accumulates turns as a Bayes filter this is what one answer does to a flat belief, p(x | a);
for plain DiaLoc-e it is an approximation. By Bayes' rule the answer model is then
p(a | x) = pi_a E_a(x) / sum_b pi_b E_b(x), with pi the answers' frequencies. Those come from
buildings the generator makes for statistics only (``observer.reference_scenes``: how often a
room has a window, a piano, two doors), never from the map at hand (``prior='frequency'``).
The evidence is tempered (E ** ``temperature``) because the model's one-turn beliefs are
over-confident where they are wrong; the default 0.5 and the frequency prior were picked on a
selection seed by how well p(a | x) predicts the observer's true answers
(``scripts/coop_answer_fit.py``). ``'em'`` (weights that make the evidence maps explain a flat
belief) and ``'flat'`` are kept for comparison.

How a question is scored. Given the belief b(x) after a turn, an answer a gives the posterior
b(x) p(a | x) / p(a) with p(a) = sum_x b(x) p(a | x). The ``entropy`` criterion is the expected
drop of the belief's entropy (the mutual information between answer and location); ``acc5``
is the expected gain of the belief mass within ``radius_m`` of the best waypoint (Euclidean
metres, the localizer knows no geodesics), i.e. the expected Acc@5 of the ``acc5`` decode.
All answers of all questions are stored as one matrix, so a turn costs a few matrix products;
the per-map work is one model step per answer (batched).

The map's answers (``answers='map'``, the default). For four kinds the map itself says what
the observer will answer: the number of doorways of the waypoint's room, whether it has a
window (floor plans only), corner, between or middle (:mod:`dialoc_ros.data.rooms`' parse),
and the room's type (the model's room reader, where it has one). For those, p(a | x) is that
answer with probability 1 - ``MAP_FLOOR`` (the reader's own probabilities for the type), the
rest spread over the answers, so that a misread room costs a little, not everything.
With ``answers='objects'`` the object reader's belief in each furniture kind per room also
gives the open, object and has questions' answers (:func:`_object_answers`).

The model's update (``update='model'``, with ``acc5``). The posterior b(x) p(a | x) is what an
ideal filter would believe after answer a; the model believes b(x) E_a(x) / E_0(x) instead
(E_0 its belief before any turn), and the node answers the waypoint that belief decodes to.
This gain is the mass of the true posterior within ``radius_m`` of that waypoint: what the
question is worth to this model rather than to an ideal one.

The model's own step (``update='step'``, with ``acc5``). The same gain without the
approximation: for a question, the model takes one real step from its current state for each
answer (batched), the belief it then holds is decoded as the ``acc5`` decode does (the
waypoint with the most belief within ``radius_m``), and the question's gain is the true
posterior's mass within ``radius_m`` of those waypoints, summed over the answers with their
p(a). Before the first turn that step is the evidence map E_a itself, so it costs nothing.
Since no decode can hold more of the posterior than its best waypoint, this gain is at most
the ideal one; questions are stepped in the order of their ideal gain and the search stops
once the best stepped gain reaches the next ideal one (or after ``lookahead`` questions), so
the question picked is the best for the model among those. The most likely answers are
stepped first, ``STEP_ROWS`` per turn at most (that bounds the cost); answers with p(a) under
``STEP_MIN_P``, or beyond that budget, are counted as leaving the decode where it is.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import time
from typing import Iterator, Mapping, Sequence

from dialoc_ros.data.rooms import parse_rooms, Rooms, spots
from dialoc_ros.data.synth.observer import (
    answer_frequencies, answer_space, OBJECT_KINDS, OPEN_TYPE_P, reference_scenes, ROOM_TYPES,
    word_answer)
from dialoc_ros.localizer import (
    DEFAULT_ANSWERS, DEFAULT_CRITERION, DEFAULT_START, DEFAULT_UPDATE, HORIZONS, STARTS, UPDATES)
from dialoc_ros.localizer.questions import choosable, Question
from dialoc_ros.localizer.session import LocalizerSession
import numpy as np
import torch

CRITERIA = ('entropy', 'acc5')
# Picked on the seed-5 benchmark (docs/coop.md) with DEFAULT_CRITERION: no "what is through the
# door" questions, whose gain the answer model over-rates (their answer is mostly the hallway).
NOT_PROPOSED = ('through',)
GAIN_UNITS = {'entropy': 'nats', 'acc5': 'of belief mass within 5 m'}
PRIORS = ('frequency', 'em', 'flat')
ANSWER_SOURCES = ('evidence', 'map', 'objects')
MAP_KINDS = ('doors', 'window', 'position', 'type')    # what the map's answer model answers
OBJECT_ANSWER_KINDS = ('open', 'object', 'has')        # and with answers='objects', these
MAP_FLOOR = 0.05          # the share of p(a | x) left to the answers the map does not give
LOOKAHEAD = 6             # update='step': at most this many questions stepped per turn
STEP_MIN_P = 0.002        # update='step': answers less likely than this are not stepped
STEP_ROWS = 40            # update='step': at most this many answers stepped per turn (cost)
PLAN_CANDIDATES = 6       # horizon=2: the questions (best one-turn gains) planned two ahead
PLAN_MIN_P = 0.005        # horizon=2: less likely answers are not followed by a second one
PLAN_CENTRES = 24         # horizon=2: the waypoints (most mass near them) a pose may end at
_FLOOR = 1e-6
# Text features of the bank's answers, per (text encoder, token limit, text), for the whole
# process: the encoder is frozen, so every chooser (one per node or coop run) shares them.
_FEATURES: dict[tuple[int, int, str], tuple[torch.Tensor, torch.Tensor]] = {}


def proposable() -> tuple[Question, ...]:
    """Return the bank questions the chooser proposes by default (all but NOT_PROPOSED kinds)."""
    return tuple(q for q in choosable() if q.kind not in NOT_PROPOSED)


@dataclass
class Suggestion:
    """The proposed question, the wording to ask it in, its expected gain, all the scores."""

    question: Question
    wording: str
    gain: float                       # nats (entropy) or belief mass (acc5)
    scores: dict[str, float]          # qid -> expected gain, every question scored
    seconds: float                    # the cost of scoring the bank


def answer_text(question: Question, answer, variant: int = 0) -> str:
    """Return the turn the model reads for ``answer``: the question's first wording, answer."""
    rng = np.random.default_rng([variant, *repr(answer).encode()])
    return f'Locator: {question.wordings[0]}\nObserver: ' \
        f'{word_answer(rng, answer, written=variant % 2 == 1)}'


@dataclass
class WaypointRooms:
    """What the map tells of each waypoint's room [N]; None where the map cannot tell."""

    doors: np.ndarray                 # int: the room's doorways
    window: np.ndarray | None         # bool: a window on its walls (None: an occupancy map)
    place: np.ndarray                 # int: 2 corner, 3 between, 4 middle (rooms.place_of)
    types: np.ndarray | None          # float [N, ROOM_TYPES]: the reader's belief in its type
    objects: np.ndarray | None = None  # float [N, OBJECT_KINDS]: p(the room holds the kind)


def waypoint_rooms(rooms: Rooms, pixels_xy: np.ndarray, px_per_m: float,
                   type_probabilities: np.ndarray | None = None,
                   object_probabilities: np.ndarray | None = None) -> WaypointRooms:
    """
    Read the rooms of waypoints at map pixels [N, 2] (x=col, y=row) from the map's parse.

    ``type_probabilities`` and ``object_probabilities`` are the readers' per room ([rooms + 1,
    ...], row 0 for no room), or None where there is no reader.
    """
    room, place = spots(rooms, pixels_xy[:, 1], pixels_xy[:, 0], px_per_m)
    types = None
    if type_probabilities is not None:
        types = type_probabilities[room][:, 1:]          # ROOM_CLASSES without 'outside'
        types = types / np.clip(types.sum(1, keepdims=True), 1e-12, None)
    return WaypointRooms(rooms.doors[room], None if rooms.occupancy else rooms.window[room],
                         place, types,
                         None if object_probabilities is None else object_probabilities[room])


def map_answers(question: Question, where: WaypointRooms) -> np.ndarray | None:
    """
    Return p(answer | waypoint) [answers, N] for ``question`` as the map says it, or None.

    None for the kinds the map does not tell (not in ``MAP_KINDS``) and for what this map
    cannot show (a window on an occupancy map, the type without a room reader).
    """
    answers = answer_space(question.kind, question.subject)
    n = len(where.doors)
    said = None
    if question.kind == 'doors':
        said = np.zeros((len(answers), n))
        said[np.clip(where.doors, 1, len(answers)) - 1, np.arange(n)] = 1.0
    elif question.kind == 'window' and where.window is not None:
        said = np.stack([where.window, ~where.window]).astype(np.float64)   # True, False
    elif question.kind == 'position':                     # corner, middle, between
        said = np.stack([where.place == 2, where.place == 4, where.place == 3]).astype(float)
    elif question.kind == 'type' and where.types is not None:
        assert [a.values[0] for a in answers] == list(ROOM_TYPES)
        said = where.types.T.astype(np.float64)
    elif question.kind in OBJECT_ANSWER_KINDS and where.objects is not None and \
            (question.kind != 'open' or where.types is not None):
        said = _object_answers(question, answers, where)
    if said is None:
        return None
    return (1 - MAP_FLOOR) * said + MAP_FLOOR / len(answers)


def _object_answers(question: Question, answers: list, where: WaypointRooms) -> np.ndarray:
    """
    p(answer | waypoint) [answers, N] for the open, object and has questions, from the readers.

    The observer names one of its room's things at random and colours are drawn uniformly, so
    with q_k the reader's belief that the room holds kind k: has:k says yes (each colour
    alike) with q_k; an object question names k with q_k / sum(q) unless the room is bare,
    prod(1 - q); an open question gives the room type with ``OPEN_TYPE_P`` (always in a bare
    room), else a kind as the object question does.
    """
    q = np.asarray(where.objects, dtype=np.float64)            # [N, KINDS]
    bare = np.prod(1.0 - q, axis=1)
    share = q / np.clip(q.sum(1, keepdims=True), 1e-12, None)
    kinds = {k: j for j, k in enumerate(OBJECT_KINDS)}
    said = np.zeros((len(answers), q.shape[0]))
    if question.kind == 'has':
        colours = len(answers) - 1
        said[:-1] = q[:, kinds[question.subject]][None] / colours
        said[-1] = 1.0 - q[:, kinds[question.subject]]
        return said
    if question.kind == 'object':
        colours: dict[str, int] = {}
        for a in answers[:-1]:
            colours[a.values[0]] = colours.get(a.values[0], 0) + 1
        for i, a in enumerate(answers[:-1]):
            said[i] = (1.0 - bare) * share[:, kinds[a.values[0]]] / colours[a.values[0]]
        said[-1] = bare
        return said
    typed = OPEN_TYPE_P + (1.0 - OPEN_TYPE_P) * bare               # open
    assert where.types is not None
    for i, a in enumerate(answers):
        said[i] = typed * where.types[:, ROOM_TYPES.index(a.values[0])] if a.kind == 'type' \
            else (1.0 - typed) * share[:, kinds[a.values[0]]]
    return said


class QuestionChooser:
    """Score the bank's questions against a session's belief; call :meth:`prepare` per map."""

    def __init__(self, session: LocalizerSession, questions: Sequence[Question] | None = None,
                 criterion: str = DEFAULT_CRITERION, prior: str = 'frequency',
                 temperature: float | Mapping[str, float] = 0.5,
                 radius_m: float = 5.0, variants: int = 1, cell_radius_m: float = 2.0,
                 batch_size: int = 64, answers: str = DEFAULT_ANSWERS,
                 update: str = DEFAULT_UPDATE, lookahead: int = LOOKAHEAD,
                 start: str = DEFAULT_START, horizon: int = 1):
        if criterion not in CRITERIA:
            raise ValueError(f'criterion {criterion!r}: expected one of {", ".join(CRITERIA)}')
        if prior not in PRIORS:
            raise ValueError(f'prior {prior!r}: expected one of {", ".join(PRIORS)}')
        if answers not in ANSWER_SOURCES:
            raise ValueError(f'answers {answers!r}: expected one of {", ".join(ANSWER_SOURCES)}')
        if update not in UPDATES:
            raise ValueError(f'update {update!r}: expected one of {", ".join(UPDATES)}')
        if update != 'answers' and criterion != 'acc5':
            raise ValueError(f'update {update!r} scores by the acc5 criterion only')
        if start not in STARTS:
            raise ValueError(f'start {start!r}: expected one of {", ".join(STARTS)}')
        if lookahead < 1:
            raise ValueError(f'lookahead must be at least 1 question, got {lookahead}')
        if horizon not in HORIZONS:
            raise ValueError(f'horizon must be 1 or 2 turns, got {horizon}')
        if horizon == 2 and (criterion != 'acc5' or update != 'answers'):
            raise ValueError("horizon 2 plans with the acc5 criterion and update 'answers' only")
        self.session = session
        self.answers, self.update = answers, update
        self.questions = tuple(questions if questions is not None else proposable())
        self.criterion, self.prior, self.temperature = criterion, prior, temperature
        self.radius_m, self.variants = radius_m, variants
        self.cell_radius_m, self.batch_size = cell_radius_m, batch_size
        self.lookahead, self.start, self.horizon = lookahead, start, horizon
        self.stepped: list[str] = []                       # update='step': the last turn's
        self.evidence_maps: np.ndarray | None = None      # [answers, waypoints] E_a(x)
        self.answer_model: np.ndarray | None = None       # [answers, waypoints] p(a | x)
        self.likelihood: np.ndarray | None = None         # [answers, waypoints] E_a / E_0,
        #                                                   for update='model' only
        self.map_rows = np.zeros(0, dtype=bool)           # answers the map's model gives
        self.initial: np.ndarray | None = None            # [waypoints] E_0, before any turn
        self.starts = np.zeros(0, dtype=np.int64)         # first row of each question
        self._row_texts: list[str] = []                    # the text each answer row reads
        self.prepare_s = 0.0

    def spans(self) -> list[tuple[int, int]]:
        """Return each question's answer rows (first, end) in the answer model's matrices."""
        ends = [int(t) for t in self.starts[1:]] + [len(self._row_texts)]
        return list(zip((int(s) for s in self.starts), ends))

    def temperature_of(self, kind: str) -> float:
        """Return the evidence's power for a question kind (one, or per kind with 'default')."""
        t = self.temperature
        return float(t) if not isinstance(t, Mapping) else float(t.get(kind, t['default']))

    # -- per map ------------------------------------------------------------------------

    def _cells(self, hw: tuple[int, int]) -> None:
        """Assign each cell of the [h, w] heatmap to its nearest waypoint (far ones dropped)."""
        grid = self.session.map
        assert grid is not None
        h, w = hw
        rows, cols = np.mgrid[0:h, 0:w]
        xy = grid.pixels_to_metres((cols.ravel() + 0.5) * grid.cols / w,
                                   (rows.ravel() + 0.5) * grid.rows / h)
        wp = self.session.waypoints_xy
        d2 = ((xy[:, None, :] - wp[None]) ** 2).sum(-1)
        self._nearest = d2.argmin(1)
        self._keep = d2.min(1) <= self.cell_radius_m ** 2
        self._hw = (h, w)
        dist = np.sqrt(((wp[:, None, :] - wp[None]) ** 2).sum(-1))
        self._within = (dist <= self.radius_m).astype(np.float64)

    def _initial_probabilities(self) -> torch.Tensor:
        """Return the model's heatmap before any turn as probabilities [h, w] (where E_0 is)."""
        with torch.no_grad():
            first = self.session.model.heatmap(
                self.session.model.initial_state(self.session.encoded)).float()
        return torch.softmax(first.flatten(1), 1).view_as(first)[0]

    def node_belief(self, probabilities: np.ndarray | torch.Tensor) -> np.ndarray:
        """Turn a heatmap's probabilities [h, w] (or [B, h, w]) into belief per waypoint."""
        p = torch.as_tensor(probabilities).double().cpu().numpy()
        flat = p.reshape(-1, self._hw[0] * self._hw[1])[:, self._keep]
        n = len(self.session.waypoints_xy)
        out = np.stack([np.bincount(self._nearest[self._keep], weights=row, minlength=n)
                        for row in flat])
        out = out / np.clip(out.sum(1, keepdims=True), 1e-300, None)
        return out if np.ndim(probabilities) == 3 else out[0]

    def _features(self, texts: list[str]) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Return the text features of each text, encoded once per process (frozen encoder)."""
        for _ in self._encoding(texts):
            pass
        key = (id(self.session.text), self.session.config.model.max_turn_tokens)
        return [_FEATURES[(*key, t)] for t in texts]

    def _encoding(self, texts: list[str]) -> Iterator[None]:
        """Encode the texts not encoded yet, yielding after each batch."""
        limit = self.session.config.model.max_turn_tokens
        key = (id(self.session.text), limit)
        todo = [t for t in dict.fromkeys(texts) if (*key, t) not in _FEATURES]
        for i in range(0, len(todo), self.batch_size):
            chunk = todo[i:i + self.batch_size]
            with torch.no_grad():
                features, mask = self.session.text(chunk, limit)
            for text, f, m in zip(chunk, features, mask):
                _FEATURES[(*key, text)] = (f[m].cpu(), m[m].cpu())
            yield

    def evidence(self, texts: list[str], state=None) -> np.ndarray:
        """
        Each text read alone as one step, as belief per waypoint [texts, N].

        From ``state`` (the model's, batch 1), or from the initial state for None.
        """
        rows: list[torch.Tensor] = []
        for _ in self._evidence_rows(texts, rows, state):
            pass
        return self.node_belief(torch.cat(rows))

    def _evidence_rows(self, texts: list[str], rows: list[torch.Tensor], state=None
                       ) -> Iterator[None]:
        """Append each batch of texts' heatmap probabilities to ``rows``, yielding after each."""
        model, encoded = self.session.model, self.session.encoded
        with torch.no_grad():
            state0 = model.initial_state(encoded) if state is None else state
        items = self._features(texts)
        for i in range(0, len(items), self.batch_size):
            chunk = items[i:i + self.batch_size]
            n = max(f.shape[0] for f, _ in chunk)
            feats = torch.zeros(len(chunk), n, chunk[0][0].shape[1])
            mask = torch.zeros(len(chunk), n, dtype=torch.bool)
            for j, (f, _) in enumerate(chunk):
                feats[j, :f.shape[0]], mask[j, :f.shape[0]] = f, True
            feats, mask = feats.to(encoded.device), mask.to(encoded.device)
            b = len(chunk)
            expand = (lambda s: s.expand(b, *s.shape[1:])) if torch.is_tensor(state0) else \
                (lambda s: type(s)(x.expand(b, *x.shape[1:]) for x in s))
            with torch.no_grad():
                stepped = model.step(encoded.expand(b, -1, -1), expand(state0), feats, mask)
                logits = model.heatmap(stepped).float()
                rows.append(torch.softmax(logits.flatten(1), 1).view_as(logits))
            yield

    def _texts(self) -> tuple[list[str], list[int]]:
        texts, starts = [], []
        for q in self.questions:
            starts.append(len(texts) // self.variants)
            for a in q.answers():
                texts += [answer_text(q, a, v) for v in range(self.variants)]
        return texts, starts

    def warm(self) -> None:
        """Encode the bank's answers and count their frequencies now (once per process)."""
        self._features(self._texts()[0])
        if self.prior == 'frequency':
            frequencies(tuple((q.kind, q.subject) for q in self.questions))

    def _where(self) -> WaypointRooms:
        """Read the waypoints' rooms from the map: the session's parse, or one made here."""
        session, grid = self.session, self.session.map
        assert grid is not None
        rooms = session.room_parse or parse_rooms(grid.rgb, 1.0 / grid.resolution_m, grid.source)
        from dialoc_ros.model import room_reader

        readers = room_reader.readers_of(session.model)
        px_per_m = 1.0 / grid.resolution_m
        read_objects = readers['object_reader'] is not None and self.answers == 'objects'
        # What the session's readers read of its parse at the map's intake, else read here.
        known = session.room_reading if rooms is session.room_parse else {}
        types = known.get('types') if readers['reader'] is not None else None
        objects = known.get('objects') if read_objects else None
        crops = None
        if rooms.count and ((readers['reader'] is not None and types is None) or
                            (read_objects and objects is None)):
            readers = room_reader.readers_of(session.model, grid.rgb, px_per_m)   # this map's
            crops = room_reader.room_crops(grid.rgb, rooms, px_per_m)
        if readers['reader'] is not None and types is None:
            types = room_reader.room_type_probabilities(readers['reader'], grid.rgb, rooms,
                                                        px_per_m, crops)
        if read_objects and objects is None:
            objects = room_reader.room_object_probabilities(readers['object_reader'], grid.rgb,
                                                            rooms, px_per_m, crops)
        return waypoint_rooms(rooms, grid.metres_to_pixels(session.waypoints_xy), px_per_m,
                              types, objects)

    def _likelihood(self, evidence: np.ndarray) -> np.ndarray:
        """Divide the evidence maps [answers, N] by the model's belief before any turn, E_0."""
        floor = _FLOOR / evidence.shape[1]
        assert self.initial is not None
        return np.clip(evidence, floor, None) / np.clip(self.initial, floor, None)[None]

    def prepare(self) -> None:
        """Compute the answer model for the session's current map and waypoints."""
        for _ in self.preparing():
            pass

    def preparing(self) -> Iterator[None]:
        """
        :meth:`prepare` in slices: yield after each batch of the bank's answers read.

        A caller with other work (the node's turns) runs a slice at a time (tens of ms on a
        large map, where the whole takes a second or more) and does that work in between.
        Until the last slice the chooser has no answer model (:attr:`ready` is False); the
        session's map and waypoints must not change meanwhile (start again if they do).
        """
        self.answer_model = None
        spent = 0.0
        started = time.perf_counter()
        texts, starts = self._texts()
        for _ in self._encoding(texts):
            spent += time.perf_counter() - started
            yield
            started = time.perf_counter()
        first = self._initial_probabilities()
        self._cells(tuple(first.shape[-2:]))
        rows: list[torch.Tensor] = []
        for _ in self._evidence_rows(texts, rows):
            spent += time.perf_counter() - started
            yield
            started = time.perf_counter()
        e = self.node_belief(torch.cat(rows))
        e = e.reshape(-1, self.variants, e.shape[1]).mean(1)
        self.starts = np.array(starts, dtype=np.int64)
        self._row_texts = texts[::self.variants]
        model = np.empty_like(e)
        priors = frequencies(tuple((q.kind, q.subject) for q in self.questions)) \
            if self.prior == 'frequency' else [self.prior] * len(self.questions)
        where = self._where() if self.answers != 'evidence' else None
        self.map_rows = np.zeros(len(e), dtype=bool)
        for (s, t), prior, q in zip(self.spans(), priors, self.questions):
            said = None if where is None else map_answers(q, where)
            if said is None:
                model[s:t] = answer_model(e[s:t], prior, self.temperature_of(q.kind))
            else:
                model[s:t], self.map_rows[s:t] = said, True
        self.initial = self.node_belief(first)               # E_0, where people start
        self.likelihood = self._likelihood(e) if self.update == 'model' else None
        self.evidence_maps, self.answer_model = e, model
        self.prepare_s = spent + time.perf_counter() - started

    @property
    def ready(self) -> bool:
        """Whether the chooser has its answer model (:meth:`prepare` has finished)."""
        return self.answer_model is not None

    # -- per turn -----------------------------------------------------------------------

    def scores(self, belief: np.ndarray) -> np.ndarray:
        """Return the expected gain of each question (``self.questions`` order) for ``belief``."""
        assert self.answer_model is not None, 'prepare() the chooser for the map first'
        b = np.asarray(belief, dtype=np.float64)
        b = b / b.sum()
        r = self.answer_model
        joint = r * b[None]                                  # p(a, x)
        p_answer = joint.sum(1)                              # p(a)
        if self.criterion == 'entropy':
            info = joint * (np.log(r) - np.log(np.clip(p_answer, 1e-300, None))[:, None])
            return np.add.reduceat(info.sum(1), self.starts)
        now = float((b @ self._within).max())
        if self.update == 'model':                           # where the model would answer
            assert self.likelihood is not None
            pick = ((self.likelihood * b[None]) @ self._within).argmax(1)
            best = (joint @ self._within)[np.arange(len(pick)), pick]
            return np.add.reduceat(best, self.starts) - now
        best = (joint @ self._within).max(1)                 # p(a) * mass near its best
        return np.add.reduceat(best, self.starts) - now

    def planned_gains(self, belief: np.ndarray, gains: np.ndarray,
                      open_: Sequence[int]) -> np.ndarray:
        """
        Replace the best one-turn ``gains`` by two-turn ones (``horizon=2``).

        For each of the ``PLAN_CANDIDATES`` questions with the best one-turn gain, and each
        of its answers, the best second question (not asked, not the first) is found for the
        posterior that answer leaves; the first question's gain is then the expected belief
        mass within ``radius_m`` after both, less the mass now. Answers under ``PLAN_MIN_P``
        count with no second question, and the pose after both is sought among the
        ``PLAN_CENTRES`` waypoints with the most mass near them after the first answer (an
        approximation that bounds the cost: a second answer only removes mass, so the best
        pose after it is most often one of those). The other questions keep their one-turn
        gain.
        """
        assert self.answer_model is not None
        b = np.asarray(belief, dtype=np.float64)
        b = b / b.sum()
        r, within = self.answer_model, self._within
        spans = self.spans()
        now = float((b @ within).max())
        out = np.array(gains, dtype=np.float64)
        allowed = np.zeros(len(self.questions), dtype=bool)
        allowed[list(open_)] = True
        for i in sorted(open_, key=lambda i: -gains[i])[:PLAN_CANDIDATES]:
            s, t = spans[i]
            first = r[s:t] * b[None]                              # p(a1, x)
            second = allowed.copy()
            second[i] = False
            total = 0.0
            for a in range(t - s):
                near = first[a] @ within                            # mass near each waypoint
                if first[a].sum() < PLAN_MIN_P or not second.any():
                    total += float(near.max())
                    continue
                centres = np.argsort(-near)[:PLAN_CENTRES]
                both = ((r * first[a][None]) @ within[:, centres]).max(1)   # p(a1, a2) * best
                total += float(np.add.reduceat(both, self.starts)[second].max())
            out[i] = total - now
        return out

    def stepped_gains(self, belief: np.ndarray, gains: np.ndarray,
                      open_: Sequence[int]) -> np.ndarray:
        """
        Replace the ideal ``gains`` by the model's own (``update='step'``), best first.

        ``belief`` [N] is the session's belief now and ``open_`` the questions that may be
        asked. Questions not stepped keep their ideal gain, an upper bound of their own.
        """
        assert self.answer_model is not None and self.evidence_maps is not None
        b = np.asarray(belief, dtype=np.float64)
        b = b / b.sum()
        out = np.array(gains, dtype=np.float64)
        spans = self.spans()
        now_mass = b @ self._within
        stay, now = int(now_mass.argmax()), float(now_mass.max())
        state = None if self.session.turns == 0 else self.session.state
        best, self.stepped = -np.inf, []
        budget = STEP_ROWS if state is not None else len(self.answer_model)   # E_a: free
        for i in sorted(open_, key=lambda i: -gains[i]):
            if len(self.stepped) >= self.lookahead or gains[i] <= best or budget <= 0:
                break
            s, t = spans[i]
            joint = self.answer_model[s:t] * b[None]             # p(a, x)
            p_answer = joint.sum(1)
            rows = np.argsort(-p_answer, kind='stable')[:budget]
            rows = rows[p_answer[rows] >= STEP_MIN_P]
            budget -= len(rows)
            picks = np.full(t - s, stay)
            if len(rows):
                after = self.evidence_maps[s + rows] if state is None else \
                    self.evidence([self._row_texts[s + r] for r in rows], state)
                picks[rows] = (after @ self._within).argmax(1)
            out[i] = float((joint @ self._within)[np.arange(t - s), picks].sum()) - now
            best = max(best, out[i])
            self.stepped.append(self.questions[i].qid)
        return out

    def suggest(self, probabilities: np.ndarray | None, asked: Sequence[str] = (),
                rng: np.random.Generator | None = None) -> Suggestion:
        """
        Propose the best question not asked yet for the belief ``probabilities`` [h, w].

        None stands for the belief before the first turn: flat over the waypoints, or with
        ``start='model'`` the model's own before any turn (E_0). ``rng`` picks the wording
        (default: the first).
        """
        started = time.perf_counter()
        n = len(self.session.waypoints_xy)
        if probabilities is not None:
            belief = self.node_belief(probabilities)
        elif self.start == 'model':
            assert self.initial is not None, 'prepare() the chooser for the map first'
            belief = self.initial
        else:
            belief = np.full(n, 1.0 / n)
        gains = self.scores(belief)
        open_ = [i for i, q in enumerate(self.questions) if q.qid not in set(asked)]
        if not open_:
            open_ = list(range(len(self.questions)))
        self.stepped = []
        if self.update == 'step':
            gains = self.stepped_gains(belief, gains, open_)
        if self.horizon == 2:
            gains = self.planned_gains(belief, gains, open_)
        best = max(open_, key=lambda i: gains[i])
        q = self.questions[best]
        wording = q.wordings[0] if rng is None else q.wordings[int(rng.integers(len(q.wordings)))]
        return Suggestion(q, wording, float(gains[best]),
                          {x.qid: float(g) for x, g in zip(self.questions, gains)},
                          time.perf_counter() - started)


@functools.cache
def frequencies(questions: tuple[tuple[str, str], ...]) -> list[np.ndarray]:
    """Return the answers' frequencies of each ``(kind, subject)`` on the reference buildings."""
    return answer_frequencies(reference_scenes(), list(questions))


def answer_model(evidence: np.ndarray, prior: str | np.ndarray = 'em', temperature: float = 1.0,
                 iterations: int = 30) -> np.ndarray:
    """
    Turn one question's evidence maps [answers, N] into p(answer | waypoint) [answers, N].

    p(a | x) is proportional to pi_a E_a(x) ** temperature. ``prior`` gives pi: an array (the
    answers' frequencies), ``'flat'``, or ``'em'``: the weights that maximise
    sum_x log sum_a pi_a E_a(x), so that the mixture of the evidence maps explains a flat
    belief over the waypoints.
    """
    e = np.clip(evidence, _FLOOR / evidence.shape[1], None) ** temperature
    pi = np.full(len(e), 1.0 / len(e))
    if isinstance(prior, np.ndarray):
        pi = prior / prior.sum()
    elif prior == 'em':
        for _ in range(iterations):
            r = pi[:, None] * e
            r /= r.sum(0, keepdims=True)
            pi = r.mean(1)
    p = pi[:, None] * e
    return p / p.sum(0, keepdims=True)
