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
The fact filter: each turn's room-level facts read from its words, matched to the map's rooms.

A layout-free second opinion beside the model's belief. A :class:`TurnReader` reads what a turn
says of the observer's room (its type, its furniture, its doors, a window, a corner or the
middle) and whether the observer moved, from the turn's text features alone (no map). Each
waypoint's room, as the room parse and the model's readers read the map, makes each of those
facts likely or not (:func:`slot_probabilities`). :class:`FactFilter` keeps, turn after turn,
the log-likelihood of what was said at every waypoint: a move to another room clears what was
said before it, a move within the room the spot facts. Its log evidence, ``weight`` times, is
added to the log of the model's final belief over the waypoints (:func:`combine`).

A checkpoint that carries a reader (``scripts/add_fact_filter.py``) and a ``model.fact_weight``
above 0 has the filter in the session (the node, ``dialoc localize``) and in ``dialoc eval``
(floor given), on its belief's cells: each cell's room. ``scripts/fact_filter.py`` trains the
reader and scores the filter over the waypoints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from dialoc_ros.data.rooms import parse_rooms, Rooms, spots
from dialoc_ros.data.way import map_to_rgb, style_mix
from dialoc_ros.model.map_labels import ROOM_CLASSES
from dialoc_ros.model.room_reader import OBJECT_KINDS, readers_of, room_input
import numpy as np
from scipy import special
import torch
from torch import nn

# What a turn can say of the observer's room, one slot each: its type, a kind of furniture in
# it (standing near it or on it says so too), its doorways (4: four or more), a window or none,
# a room of a type through one of its doorways, the observer in a corner or the middle, and in
# a corridor by the doorway of a room of a type.
SLOTS: tuple[tuple, ...] = (tuple(('type', t) for t in ROOM_CLASSES[1:])
                            + tuple(('object', k) for k in OBJECT_KINDS)
                            + tuple(('doors', n) for n in (1, 2, 3, 4))
                            + (('window', True), ('window', False), ('corner',), ('middle',))
                            + tuple(('through', t) for t in ROOM_CLASSES[1:])
                            + tuple(('hall_door', t) for t in ROOM_CLASSES[1:]))
SLOT_INDEX = {s: i for i, s in enumerate(SLOTS)}
# The spot's slots: a move within the room clears them, the room's stay.
SPOT_SLOTS = np.array([s[0] in ('corner', 'middle', 'hall_door') for s in SLOTS])
# A corridor's doorway is the one the observer stands by within this distance (dialogs.py).
HALL_DOOR_M = 1.8
# How the observer moved before the turn, as the generator's facts say it.
MOVES = ('', 'room', 'within')
# A fact the map reads as false still leaves this much likelihood (reading and wording err).
EPS = 0.1


def _slot(fact: tuple) -> tuple | None:
    kind = fact[0]
    if kind == 'doors':
        return ('doors', min(int(fact[1]), 4))
    if kind in ('object', 'type', 'through', 'hall_door'):
        return (kind, fact[1])
    if kind in ('near', 'on'):
        return ('object', fact[1])
    if kind in ('window', 'corner', 'middle'):
        return tuple(fact)
    return None


def slot_labels(facts: Sequence[tuple]) -> np.ndarray:
    """Return one turn's generator facts as 0/1 over :data:`SLOTS` (other facts are left out)."""
    out = np.zeros(len(SLOTS), np.float32)
    for fact in facts:
        index = SLOT_INDEX.get(_slot(fact))
        if index is not None:
            out[index] = 1.0
    return out


def pooled(features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Pool a turn's token features [B, N, D] (``mask`` [B, N]) to their mean and max, [B, 2D]."""
    m = mask[..., None].to(features.dtype)
    mean = (features * m).sum(1) / m.sum(1).clamp(min=1)
    peak = features.masked_fill(~mask[..., None], float('-inf')).amax(1)
    return torch.cat([mean, torch.where(torch.isfinite(peak), peak, torch.zeros_like(peak))], -1)


class TurnReader(nn.Module):
    """Read a turn's room-level facts and its move from its text features (no map)."""

    def __init__(self, text_dim: int = 384, hidden: int = 384,
                 slots: Sequence[tuple] = SLOTS):
        """``slots``: those it reads, :data:`SLOTS` or (a reader saved before some) a subset."""
        super().__init__()
        self.slots = [tuple(s) for s in slots]
        self.columns = np.array([SLOT_INDEX[s] for s in self.slots], int)
        self.net = nn.Sequential(nn.Linear(2 * text_dim, hidden), nn.GELU(), nn.Dropout(0.1),
                                 nn.Linear(hidden, len(self.slots) + len(MOVES)))

    def forward(self, features: torch.Tensor, mask: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Return the logits of the slots it reads [B, slots] and of the moves [B, MOVES]."""
        out = self.net(pooled(features.float(), mask))
        return out[:, :len(self.slots)], out[:, len(self.slots):]

    @torch.no_grad()
    def read(self, features: torch.Tensor, mask: torch.Tensor
             ) -> list[tuple[np.ndarray, float, float]]:
        """
        Per turn: how surely it says each of :data:`SLOTS`, P(moved to another room), P(within).

        A slot the reader does not read is never said (0). Its forward in numpy without BLAS
        (as :func:`_weighed`; the node calls it every turn beside its own thread pools).
        """
        self.eval()
        x = pooled(features.float(), mask).numpy().astype(np.float64)
        first, last = self.net[0], self.net[-1]
        h = np.einsum('bi,oi->bo', x, first.weight.numpy()) + first.bias.numpy()
        h = 0.5 * h * (1.0 + special.erf(h / np.sqrt(2.0)))          # GELU
        out = np.einsum('bi,oi->bo', h, last.weight.numpy()) + last.bias.numpy()
        n = len(self.slots)
        q = np.zeros((len(out), len(SLOTS)), np.float32)
        q[:, self.columns] = special.expit(out[:, :n])
        p = special.softmax(out[:, n:], axis=-1)
        return [(q[i], float(p[i, 1]), float(p[i, 2])) for i in range(len(q))]


# A checkpoint's key for the turn reader it carries (scripts/add_fact_filter.py).
PAYLOAD_KEY = 'turn_reader'


def reader_entry(reader: TurnReader) -> dict:
    """Return the reader as saved: its weights with the slots it reads."""
    return {'slots': [list(s) for s in reader.slots], 'moves': list(MOVES),
            'state': {k: v.detach().cpu() for k, v in reader.state_dict().items()}}


def _from_entry(saved, where: str) -> TurnReader:
    slots = [tuple(s) for s in saved.get('slots', [])] if isinstance(saved, dict) else []
    unknown = [s for s in slots if s not in SLOT_INDEX]
    if not slots or unknown or len(set(slots)) != len(slots):
        raise ValueError(f'turn reader {where}: written for other slots than this version reads'
                         + (f' ({unknown[0]!r} among them)' if unknown else ''))
    hidden, inputs = saved['state']['net.0.weight'].shape
    reader = TurnReader(inputs // 2, hidden, slots=slots)
    reader.load_state_dict(saved['state'])
    return reader.eval()


def reader_of(payload: dict, where: str = 'checkpoint') -> TurnReader | None:
    """Return the turn reader a checkpoint's payload carries, or None."""
    saved = payload.get(PAYLOAD_KEY)
    return None if saved is None else _from_entry(saved, where)


def save_reader(reader: TurnReader, path: Path | str) -> None:
    """Write the reader's weights with the slots it reads (a change of slots is refused)."""
    torch.save(reader_entry(reader), path)


def load_reader(path: Path | str) -> TurnReader:
    """Read a reader :func:`save_reader` wrote; one line naming the file if it does not fit."""
    try:
        saved = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as e:                   # noqa: B902 torch raises several types
        raise ValueError(f'turn reader {path}: not readable '
                         f'({str(e).splitlines()[0][:120]})') from None
    return _from_entry(saved, str(path))


def train_reader(features: Sequence[torch.Tensor], slots: np.ndarray, moves: Sequence[int],
                 epochs: int = 120, seed: int = 0, batch_size: int = 256) -> TurnReader:
    """
    Train a reader on turns' token features [n_i, D], their slot labels and moves.

    Binary cross-entropy on the slots (ten times, against the move's cross-entropy), AdamW at
    1e-3; the features are pooled once.
    """
    torch.manual_seed(seed)
    x = torch.stack([pooled(f.float()[None], torch.ones(1, len(f), dtype=torch.bool))[0]
                     for f in features])
    y, m = torch.as_tensor(slots, dtype=torch.float32), torch.as_tensor(list(moves))
    reader = TurnReader(x.shape[1] // 2)
    opt = torch.optim.AdamW(reader.parameters(), 1e-3, weight_decay=0.01)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        reader.train()
        order = torch.randperm(len(x), generator=generator)
        for i in range(0, len(x), batch_size):
            b = order[i:i + batch_size]
            out = reader.net(x[b])
            loss = 10 * nn.functional.binary_cross_entropy_with_logits(out[:, :len(SLOTS)], y[b]) \
                + nn.functional.cross_entropy(out[:, len(SLOTS):], m[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
    return reader.eval()


def slot_probabilities(rooms: Rooms, reading: dict[str, np.ndarray], rows: np.ndarray,
                       cols: np.ndarray, px_per_m: float) -> np.ndarray:
    """
    Say how likely each slot is true at each spot (pixel ``rows``, ``cols``): float [n, SLOTS].

    ``reading`` is what :func:`~dialoc_ros.model.room_reader.room_input` fills: ``'types'``
    (needed) and ``'objects'``. The parse gives the doorways, the window (none on an occupancy
    map: 0.5) and the place; a corridor is a hallway whatever the reader says. Spots outside
    every room are 0.5 throughout.
    """
    room, place = spots(rooms, rows, cols, px_per_m)
    out = np.full((len(room), len(SLOTS)), 0.5)
    room_types = _room_types(rooms, reading['types'])
    types, through = room_types[room], _through(rooms, room_types)[room]
    hall_door = _hall_door(rooms, room_types, room, rows, cols, px_per_m)
    objects = reading.get('objects')
    for i, slot in enumerate(SLOTS):
        kind = slot[0]
        if kind in ('type', 'through', 'hall_door'):
            c = ROOM_CLASSES.index(slot[1])
            out[:, i] = {'type': types, 'through': through, 'hall_door': hall_door}[kind][:, c]
        elif kind == 'object' and objects is not None:
            out[:, i] = objects[room, OBJECT_KINDS.index(slot[1])]
        elif kind == 'doors':
            out[:, i] = np.minimum(rooms.doors[room], 4) == slot[1]
        elif kind == 'window' and not rooms.occupancy:
            out[:, i] = rooms.window[room] == slot[1]
        elif kind == 'corner':
            out[:, i] = place == 2
        elif kind == 'middle':
            out[:, i] = place == 4
    out[room == 0] = 0.5
    return out


def _room_types(rooms: Rooms, types: np.ndarray) -> np.ndarray:
    """Each room's type probabilities [n + 1, ROOM_CLASSES]; a corridor is a hallway."""
    out = np.array(types, float)
    hall = ROOM_CLASSES.index('hallway')
    out[:, hall] = np.maximum(out[:, hall], rooms.hallways[:len(out)])
    return out


def _through(rooms: Rooms, room_types: np.ndarray) -> np.ndarray:
    """P(a doorway of each room leads to a room of each type) [n + 1, ROOM_CLASSES]."""
    none = np.ones_like(room_types)
    for joined in rooms.door_rooms:
        for a in joined:
            for b in joined:
                if a != b:
                    none[a] *= 1 - room_types[b]
    return 1 - none


def _hall_door(rooms: Rooms, room_types: np.ndarray, room: np.ndarray, rows: np.ndarray,
               cols: np.ndarray, px_per_m: float) -> np.ndarray:
    """P(a spot in a corridor by the doorway of a room of each type) [n, ROOM_CLASSES]."""
    out = np.zeros((len(room), room_types.shape[1]))
    if not len(rooms.door_rooms):
        return out
    corridor = room_types[room, ROOM_CLASSES.index('hallway')]
    d = np.hypot(np.asarray(rows, float)[:, None] - rooms.door_px[None, :, 0],
                 np.asarray(cols, float)[:, None] - rooms.door_px[None, :, 1])
    own = np.zeros((len(room_types), len(rooms.door_rooms)), bool)   # room r has doorway k
    for k, joined in enumerate(rooms.door_rooms):
        own[list(joined), k] = True
    d = np.where(own[room], d, np.inf)
    nearest = np.argmin(d, 1)
    by_door = d[np.arange(len(room)), nearest] < HALL_DOOR_M * px_per_m
    for k, joined in enumerate(rooms.door_rooms):
        for r in joined:
            at = by_door & (nearest == k) & (room == r)
            out[at] = corridor[at, None] * room_types[[o for o in joined if o != r]].max(0)
    return out


def cell_probabilities(rooms: Rooms, reading: dict[str, np.ndarray], px_per_m: float,
                       hw: tuple[int, int]) -> np.ndarray:
    """:func:`slot_probabilities` at the centres of an [h, w] belief over the whole map."""
    h, w = hw
    rows, cols = rooms.member.shape
    rr, cc = np.meshgrid((np.arange(h) + 0.5) * rows / h, (np.arange(w) + 0.5) * cols / w,
                         indexing='ij')
    return slot_probabilities(rooms, reading, rr.ravel(), cc.ravel(), px_per_m)


def heard(said: np.ndarray, to_room: float, within: float, sure: float = 0.5) -> list[str]:
    """
    Say in words what a turn's reading heard: the slots said above ``sure``, then the move.

    For an operator (``dialoc localize``, the node's diagnostics): "kitchen", "a sofa",
    "2 doors", "a window", "no window", "in a corner", "in the middle", "a bedroom through a
    doorway", "by the kitchen's door", "moved to another room", "moved within the room".
    """
    words = [_slot_words(SLOTS[i]) for i in np.flatnonzero(np.asarray(said) > sure)]
    if to_room > sure:
        words.append('moved to another room')
    elif within > sure:
        words.append('moved within the room')
    return words


def _slot_words(slot: tuple) -> str:
    kind, value = slot[0], slot[1] if len(slot) > 1 else None
    if kind == 'type':
        return value
    if kind == 'object':
        return f'a {value}'
    if kind == 'doors':
        return '4 or more doors' if value == 4 else f'{value} door' + ('s' if value > 1 else '')
    if kind == 'window':
        return 'a window' if value else 'no window'
    if kind == 'through':
        return f'a {value} through a doorway'
    if kind == 'hall_door':
        return f"by the {value}'s door"
    return {'corner': 'in a corner', 'middle': 'in the middle'}[kind]


def _weighed(log_likelihood: np.ndarray, said: np.ndarray) -> np.ndarray:
    """
    Return ``log_likelihood @ said`` over the slots a turn says at all (> 1e-3).

    Without BLAS: a BLAS matrix-vector product wakes its thread pool beside the node's others
    on every turn, for a few hundred thousand multiply-adds.
    """
    at = np.flatnonzero(said > 1e-3)
    return np.einsum('ij,j->i', log_likelihood[:, at], said[at])


class FactFilter:
    """The log-likelihood of what the turns said of the room, at each spot, turn by turn."""

    def __init__(self, probabilities: np.ndarray):
        log_likelihood = np.log(EPS + (1 - 2 * EPS) * np.asarray(probabilities, float))
        # The room's slots and the spot's apart, once: every turn weighs both.
        self._room_ll = np.ascontiguousarray(log_likelihood[:, ~SPOT_SLOTS])
        self._spot_ll = np.ascontiguousarray(log_likelihood[:, SPOT_SLOTS])
        self.reset()

    def reset(self) -> None:
        """Forget every turn."""
        n = len(self._room_ll)
        self._room, self._spot = np.zeros(n), np.zeros(n)

    def update(self, said: np.ndarray, to_room: float, within: float) -> None:
        """Add a turn: how surely it says each slot, and how likely the observer moved."""
        said = np.asarray(said, float)
        self._room = (1 - to_room) * self._room + _weighed(self._room_ll, said[~SPOT_SLOTS])
        self._spot = max(0.0, 1 - to_room - within) * self._spot + \
            _weighed(self._spot_ll, said[SPOT_SLOTS])

    @property
    def log_evidence(self) -> np.ndarray:
        """Return the log-likelihood of the turns so far at each spot."""
        return self._room + self._spot


def read_map(model: nn.Module, dataset, scan: str, floor: int, style: str
             ) -> tuple[Rooms, dict[str, np.ndarray], float]:
    """Parse a WAY map and read its rooms with ``model``'s readers: (rooms, reading, px/m)."""
    rgb = map_to_rgb(dataset.load_map(scan, floor, style))
    px_per_m = dataset.px_per_m(scan, floor)
    rooms, reading = parse_rooms(rgb, px_per_m), {}
    room_input(rgb, px_per_m, (8, 8), rooms=rooms, reading=reading,
               **readers_of(model, rgb, px_per_m))
    return rooms, reading, px_per_m


def batch_evidence(model: nn.Module, data, batch, floors: list[int], hw: tuple[int, int],
                   cache: dict) -> torch.Tensor | None:
    """
    Return the filter's weighted log evidence [B, T, h, w] for an eval batch on ``floors``' maps.

    ``data`` is an :class:`~dialoc_ros.model.data.EpisodeDataset`, ``batch`` its collated
    batch. None when the model has no turn reader or no weight, or reads the dialog in one
    piece. Each map's parse and reading are kept in ``cache``.
    """
    reader = getattr(model, 'fact_reader', None)
    weight = model.config.fact_weight if reader is not None else 0.0
    if not weight or data.text_form != 'turns':
        return None
    style = style_mix(data.style)[0]
    out = torch.zeros(batch.texts.shape[0], batch.texts.shape[1], *hw)
    for j, i in enumerate(batch.index):
        e = data.episodes[int(i)]
        key = (e.scan, floors[j], style)
        if key not in cache:
            cache[key] = cell_probabilities(*read_map(model, data.dataset, *key), hw)
        facts = FactFilter(cache[key])
        turns = reader.read(batch.texts[j].float().cpu(), batch.text_masks[j].cpu())
        for t, (said, to_room, within) in enumerate(turns):
            facts.update(said, to_room, within)
            out[j, t] = torch.from_numpy(weight * facts.log_evidence.reshape(hw))
    return out


def log_worth(logits: torch.Tensor, evidence: torch.Tensor) -> torch.Tensor:
    """
    Return what the filter's evidence is worth under a belief: log sum_cells p(cell) e^E, [...].

    ``logits`` and ``evidence`` are [..., h, w]: the model's belief and the weighted log evidence
    on its cells. Across the floors of a building it weighs each floor's share (the joint
    posterior over floor and cell, ``model.fact_floors``).
    """
    flat = logits.float().flatten(-2)
    return (flat + evidence.float().flatten(-2)).logsumexp(-1) - flat.logsumexp(-1)


def combine(belief: np.ndarray, log_evidence: np.ndarray, weight: float) -> np.ndarray:
    """Multiply a belief over spots by the filter's evidence, ``weight`` times; renormalised."""
    log_p = np.log(np.maximum(np.asarray(belief, float), 1e-12)) + weight * log_evidence
    p = np.exp(log_p - log_p.max())
    return p / p.sum()
