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
The rooms as a model reads them: the parsed room facts and the room reader's types.

:func:`room_input` is what ``model.room_facts`` (and ``model.room_types``) models take with a
map. The room reader is a small CNN that names a room's type from its crop of the map.

A dialog's first turn usually names the room ("I'm in a kitchen"), and the type is read from
the furniture drawn in the room: a stove, a bed, a toilet. At the ViT's 224 pixels those glyphs
are a few pixels wide; here each room that :func:`dialoc_ros.data.rooms.parse_rooms` finds is
cut out of the map at its own resolution, resized to ``CROP`` x ``CROP`` and classified into
``ROOM_CLASSES``. ``model.room_types`` writes the predicted type into every cell of the room
(beside ``model.room_facts``); the reader is trained apart (:func:`train_room_reader`, on a
synthetic root's training buildings, whose generator knows each room's type) and frozen.

The object reader (``model.room_objects``) is the same CNN trained to tell which kinds of
furniture (``OBJECT_KINDS``) stand in a room, one sigmoid per kind. A later turn names what
the observer sees ("there's a piano by the wall"); the kinds read per room are written into the
room's cells, one yes or no per kind, so that the fusion can match the words to the rooms that
hold that furniture.
"""

from __future__ import annotations

import json
from pathlib import Path
import time
from typing import Sequence

from dialoc_ros.data.rooms import is_lidar_map, parse_rooms, room_cells, Rooms
from dialoc_ros.data.way import DEFAULT_MAP_STYLES, MAP_STYLES
from dialoc_ros.model.map_labels import ITEM_CLASSES, ROOM_CLASSES
import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

CROP = 96                   # pixels of a room's crop, each side
MARGIN_M = 0.3              # the crop reaches this far past the room's walls
READ_BATCH = 8              # crops read at once: a map's eighty rooms at once held 100 MB
OBJECT_KINDS = ITEM_CLASSES[1:]     # what the object reader tells, one yes or no each
TARGETS = ('type', 'objects')


class RoomReader(nn.Module):
    """
    Room crops uint8 [B, 3, CROP, CROP] to logits [B, classes].

    ``classes``: ``len(ROOM_CLASSES)`` room types (the room reader), or ``len(OBJECT_KINDS)``
    independent yes-or-no logits (the object reader).
    """

    def __init__(self, width: int = 32, classes: int = len(ROOM_CLASSES)):
        super().__init__()
        layers, c = [], 3
        for out in (width, 2 * width, 3 * width, 4 * width):
            layers += [nn.Conv2d(c, out, 3, stride=2, padding=1), nn.ReLU(),
                       nn.Conv2d(out, out, 3, padding=1), nn.ReLU()]
            c = out
        self.net = nn.Sequential(*layers)
        self.head = nn.Linear(c, classes)

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        """Classify each crop."""
        x = self.net(crops.float().div(127.5).sub(1.0))
        return self.head(x.mean((2, 3)))


def room_crops(rgb: np.ndarray, rooms: Rooms, px_per_m: float) -> torch.Tensor:
    """Cut every room of ``rooms`` out of ``rgb`` [rows, cols, 3]: uint8 [count, 3, CROP, CROP]."""
    h, w = rgb.shape[:2]
    image = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)   # uint8, no copy
    margin = MARGIN_M * px_per_m
    crops = []
    for r0, c0, r1, c1 in rooms.boxes[1:]:
        r0, c0 = max(int(r0 - margin), 0), max(int(c0 - margin), 0)
        r1, c1 = min(int(np.ceil(r1 + margin)), h), min(int(np.ceil(c1 + margin)), w)
        piece = image[:, r0:max(r1, r0 + 1), c0:max(c1, c0 + 1)][None].float()
        crops.append(F.interpolate(piece, size=(CROP, CROP), mode='area'
                                   if min(piece.shape[-2:]) >= CROP else 'bilinear')[0])
    if not crops:
        return torch.zeros(0, 3, CROP, CROP, dtype=torch.uint8)
    return torch.stack([c.round_().clamp_(0, 255).to(torch.uint8) for c in crops])


@torch.no_grad()
def _reader_logits(reader: RoomReader, crops: torch.Tensor) -> torch.Tensor:
    """Run ``reader`` in eval mode on the rooms' :func:`room_crops`: logits [count, classes]."""
    was = reader.training
    reader.eval()
    crops = crops.to(next(reader.parameters()).device)
    # READ_BATCH crops at a time, the last batch padded: the activations of a whole map's
    # rooms at once would stay in the node's memory (it keeps what it frees), and with one
    # batch shape a room's logits no longer depend on how many rooms its map has.
    count = len(crops)
    padded = torch.cat([crops, crops.new_zeros(-count % READ_BATCH, *crops.shape[1:])])
    logits = torch.cat([reader(padded[i:i + READ_BATCH]).float().cpu()
                        for i in range(0, len(padded), READ_BATCH)]) if count else \
        reader(crops).float().cpu()
    reader.train(was)
    return logits[:count]


def _crops(rgb: np.ndarray, rooms: Rooms, px_per_m: float, crops: torch.Tensor | None
           ) -> torch.Tensor:
    """Return the rooms' crops as given (cut once for two readers), or cut them."""
    return room_crops(rgb, rooms, px_per_m) if crops is None else crops


def room_type_probabilities(reader: RoomReader, rgb: np.ndarray, rooms: Rooms,
                            px_per_m: float, crops: torch.Tensor | None = None) -> np.ndarray:
    """
    Return the reader's belief in each room's type: float [count + 1, ROOM_CLASSES].

    ``crops``: :func:`room_crops` of these rooms where the caller has them already (so do the
    three functions below).
    """
    out = np.zeros((rooms.count + 1, len(ROOM_CLASSES)))
    out[0, 0] = 1.0                              # no room: outside
    if rooms.count:
        logits = _reader_logits(reader, _crops(rgb, rooms, px_per_m, crops))
        logits[:, 0] = -torch.inf               # every parsed room is a room, not 'outside'
        out[1:] = torch.softmax(logits, 1).numpy()
    return out


def read_room_types(reader: RoomReader, rgb: np.ndarray, rooms: Rooms,
                    px_per_m: float, crops: torch.Tensor | None = None) -> np.ndarray:
    """Name each room's type: int64 [count + 1] indices into ``ROOM_CLASSES`` (0: no room)."""
    return room_type_probabilities(reader, rgb, rooms, px_per_m, crops).argmax(1).astype(
        np.int64)


def _object_logits(reader: RoomReader, rgb: np.ndarray, rooms: Rooms, px_per_m: float,
                   crops: torch.Tensor | None = None) -> torch.Tensor:
    """Return the object reader's logits per room and kind: [count, KINDS]."""
    if not rooms.count:
        return torch.zeros(0, len(OBJECT_KINDS))
    return _reader_logits(reader, _crops(rgb, rooms, px_per_m, crops))


def _objects_of(logits: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """From the object logits [count, KINDS]: the beliefs and the kinds seen, row 0 no room."""
    belief = np.zeros((len(logits) + 1, len(OBJECT_KINDS)))
    seen = np.zeros((len(logits) + 1, len(OBJECT_KINDS)), np.int64)
    belief[1:], seen[1:] = torch.sigmoid(logits).numpy(), (logits > 0).numpy()
    return belief, seen


def room_object_probabilities(reader: RoomReader, rgb: np.ndarray, rooms: Rooms,
                              px_per_m: float, crops: torch.Tensor | None = None) -> np.ndarray:
    """Return the object reader's belief that each room holds each kind: [count + 1, KINDS]."""
    return _objects_of(_object_logits(reader, rgb, rooms, px_per_m, crops))[0]


def read_room_objects(reader: RoomReader, rgb: np.ndarray, rooms: Rooms, px_per_m: float,
                      crops: torch.Tensor | None = None) -> np.ndarray:
    """Tell the furniture kinds of each room: int64 [count + 1, OBJECT_KINDS], 1 where seen."""
    return _objects_of(_object_logits(reader, rgb, rooms, px_per_m, crops))[1]


def room_input(rgb: np.ndarray, px_per_m: float, cell_hw: tuple[int, int],
               source: str = 'map', reader: nn.Module | None = None,
               rooms: Rooms | None = None, object_reader: nn.Module | None = None,
               reading: dict[str, np.ndarray] | None = None) -> torch.Tensor:
    """
    Read a map's room facts from its pixels alone, as a ``model.room_facts`` model takes them.

    ``rgb`` uint8 [rows, cols, 3] at its own resolution (``px_per_m`` pixels per metre);
    returns int64 [4, *cell_hw]: three labels in the classes of ``FACT_SIZES`` (``IGNORE`` where
    the map cannot show a fact, the window on occupancy maps), then the cell's room number (0
    outside), as :func:`dialoc_ros.data.rooms.room_cells` gives them. With a ``reader``
    (``model.room_types``' :class:`RoomReader`), a fifth channel:
    the room's type as the reader names it (``ROOM_CLASSES``; 0 outside). With an
    ``object_reader`` (``model.room_objects``, which needs the room reader too), one channel
    more per kind of ``OBJECT_KINDS``: 1 where the cell's room holds that furniture. ``rooms``
    is the map's parse where the caller has it already. ``reading``, a dict, receives what the
    readers believe, for a caller that asks the same of the map later (the question chooser):
    ``'types'`` :func:`room_type_probabilities`, ``'objects'`` :func:`room_object_probabilities`.
    """
    if object_reader is not None and reader is None:
        raise ValueError('room_input: the object reader comes after the room reader; give both')
    rooms = parse_rooms(rgb, px_per_m, source) if rooms is None else rooms
    cells = room_cells(rooms, cell_hw, px_per_m)
    crops = room_crops(rgb, rooms, px_per_m) if reader is not None and rooms.count else None
    reading = {} if reading is None else reading
    if reader is not None:
        reading['types'] = room_type_probabilities(reader, rgb, rooms, px_per_m, crops)
        types = reading['types'].argmax(1).astype(np.int64)      # read_room_types
        cells = np.concatenate([cells, types[cells[3]][None]])
    if object_reader is not None:
        reading['objects'], objects = _objects_of(
            _object_logits(object_reader, rgb, rooms, px_per_m, crops))
        cells = np.concatenate([cells, objects[cells[3]].transpose(2, 0, 1)])
    return torch.from_numpy(cells)


def readers_of(model: nn.Module | None, rgb: np.ndarray | None = None,
               px_per_m: float = 0.0) -> dict[str, nn.Module | None]:
    """
    Return :func:`room_input`'s ``reader`` and ``object_reader`` of ``model`` (None: none).

    Given the map (``rgb`` at ``px_per_m``), a model with ``model.lidar_readers`` reads a lidar
    map (:func:`~dialoc_ros.data.rooms.is_lidar_map`) with its lidar readers.
    """
    if getattr(model, 'lidar_room_reader', None) is not None and rgb is not None and \
            is_lidar_map(rgb, px_per_m):
        return {'reader': model.lidar_room_reader,
                'object_reader': getattr(model, 'lidar_object_reader', None)}
    return {'reader': getattr(model, 'room_reader', None),
            'object_reader': getattr(model, 'room_object_reader', None)}


def model_room_input(model: nn.Module, rgb: np.ndarray, px_per_m: float,
                     source: str = 'map', rooms: Rooms | None = None,
                     reading: dict[str, np.ndarray] | None = None) -> torch.Tensor:
    """Return :func:`room_input` for ``model``: its cell grid and its readers for this map."""
    return room_input(rgb, px_per_m, model.config.cell_hw, source, rooms=rooms,
                      reading=reading, **readers_of(model, rgb, px_per_m))


def load_reader_weights(reader: RoomReader, path: Path | str, target: str = 'type',
                        setting: str = 'model.room_reader') -> None:
    """
    Load a reader's weights into ``reader``: a ``reader.pt``, or a checkpoint's reader.

    ``path`` is :func:`train_room_reader`'s ``reader.pt`` or a DiaLoc checkpoint ('default' for
    the bundled one), whose reader of ``target`` ('type' or 'objects') is taken. Any failure is
    one line naming ``setting`` and the file.
    """
    state = _reader_state(path, target, setting)
    try:
        reader.load_state_dict(state)
    except (RuntimeError, ValueError) as e:
        raise ValueError(f"{setting}: {path} is not a room reader's weights "
                         f'({str(e).strip().splitlines()[0][:160]})') from None


def frozen_reader(target: str, path: Path | str = '', setting: str = 'model.room_reader'
                  ) -> RoomReader:
    """
    Return a frozen reader of ``target`` ('type' or 'objects'), with ``path``'s weights if given.

    What a model holds for ``model.room_types``, ``model.room_objects`` and their lidar pair;
    ``setting`` names the field in any failure (:func:`load_reader_weights`).
    """
    classes = len(ROOM_CLASSES) if target == 'type' else len(OBJECT_KINDS)
    reader = RoomReader(classes=classes).requires_grad_(False)
    if path:
        load_reader_weights(reader, path, target, setting)
    return reader


def _reader_state(path: Path | str, target: str, setting: str = 'room reader init'
                  ) -> dict[str, torch.Tensor]:
    """Return the weights of a ``reader.pt``, or of a checkpoint's reader of ``target``."""
    from dialoc_ros.model.saving import CheckpointError, load_file, resolve

    source = resolve(path)
    if not source.is_file():
        raise FileNotFoundError(f'{setting}: {path} not found')
    try:
        state = load_file(source)
    except CheckpointError as e:                  # a torn or foreign file
        reason = e.reason.strip().splitlines()[0]
        raise ValueError(f"{setting}: {path} is not a room reader's weights "
                         f'({reason[:160]})') from None
    if isinstance(state, dict) and 'model' in state and isinstance(state['model'], dict):
        prefix = 'room_reader.' if target == 'type' else 'room_object_reader.'
        state = {k[len(prefix):]: v for k, v in state['model'].items() if k.startswith(prefix)}
        if not state:
            raise ValueError(f'{setting}: {path}: the checkpoint has no '
                             f'{prefix[:-1]} (model.room_types / model.room_objects)')
    if not isinstance(state, dict):
        raise ValueError(f"{setting}: {path} is not a room reader's weights (a "
                         f'{type(state).__name__}, not a dict of tensors)')
    return state


def _labelled_crops(root: Path | str, split: str, buildings: int | None, styles: tuple[str, ...],
                    target: str = 'type') -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """
    Crops of every parsed room of a synthetic root's split, with the generator's labels.

    ``target`` 'type': the room's type (int64 [N]); 'objects': its furniture kinds (float
    [N, OBJECT_KINDS], 1 where the room holds one).
    """
    from dialoc_ros.data.synth.observer import load_scenes
    from dialoc_ros.data.way import map_to_rgb, WayDataset

    dataset = WayDataset(root)
    summary = json.loads((Path(root) / 'summary.json').read_text(encoding='utf-8'))
    scans = summary['buildings'][split][:buildings]
    scenes = load_scenes(root, scans)
    crops, labels, style_of = [], [], []
    for scan in scans:
        building = scenes[scan].building
        for floor in building.floors:
            px_per_m = dataset.px_per_m(scan, floor.level)
            for s, style in enumerate(styles):
                rgb = map_to_rgb(dataset.load_map(scan, floor.level, style))
                rooms = parse_rooms(rgb, px_per_m)
                keep, found = [], []
                for i, (r0, c0, r1, c1) in enumerate(rooms.boxes[1:]):
                    x, y = (c0 + c1) / 2 / px_per_m, (r0 + r1) / 2 / px_per_m
                    room = next((r for r in floor.rooms if r.rect.x0 <= x < r.rect.x1
                                 and r.rect.y0 <= y < r.rect.y1), None)
                    if room is not None and (target != 'type' or room.room_type in ROOM_CLASSES):
                        keep.append(i)          # (other families' types are not classes)
                        kinds = {item.kind for item in room.items}
                        found.append(ROOM_CLASSES.index(room.room_type) if target == 'type'
                                     else [float(k in kinds) for k in OBJECT_KINDS])
                if keep:
                    crops.append(room_crops(rgb, rooms, px_per_m)[keep])
                    labels += found
                    style_of += [s] * len(keep)
    return torch.cat(crops), torch.tensor(labels), torch.tensor(style_of)


def train_room_reader(root: Path | str, out: Path | str, held_out: Path | str | None = None,
                      buildings: int | None = None, epochs: int = 8, seed: int = 0,
                      lr: float = 2e-3, batch_size: int = 64, threads: int = 0,
                      progress: bool = True, target: str = 'type',
                      styles: Sequence[str] = DEFAULT_MAP_STYLES,
                      init: Path | str | None = None
                      ) -> dict:
    """
    Train a :class:`RoomReader` on the rooms of ``root``'s training buildings in ``styles``.

    ``target`` 'type' trains the room reader (cross-entropy over ``ROOM_CLASSES``), 'objects'
    the object reader (a yes-or-no cross-entropy per kind of ``OBJECT_KINDS``). Crops are
    flipped and turned by quarter turns at random (neither changes). ``held_out`` (another
    synthetic root) is scored after every epoch on its valUnseen rooms, per style. Writes
    ``OUT/reader.pt`` (the weights) and ``OUT/summary.json``; returns it. ``init`` starts from
    a reader's weights (a ``reader.pt``, or a checkpoint whose model has that reader); with
    ``epochs`` 0 that reader is only scored on ``held_out`` (an "epoch 0" row).
    """
    if target not in TARGETS:
        raise ValueError(f'room reader target {target!r}: expected one of {", ".join(TARGETS)}')
    styles = tuple(styles)
    if not styles or any(s not in MAP_STYLES for s in styles):
        raise ValueError(f'room reader styles {",".join(styles)}: expected some of '
                         f'{", ".join(MAP_STYLES)}')
    if epochs < 0 or (epochs == 0 and not (init and held_out)):
        raise ValueError(f'room reader epochs {epochs}: expected 1 or more (0 only scores '
                         'an --init reader on a --held-out root)')
    if threads:
        torch.set_num_threads(threads)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    x, y, _ = _labelled_crops(root, 'train', buildings, styles, target) if epochs else \
        (torch.zeros(0), torch.zeros(0), torch.zeros(0))
    test = _labelled_crops(held_out, 'valUnseen', None, styles, target) if held_out else None
    torch.manual_seed(seed)
    reader = RoomReader(classes=len(ROOM_CLASSES) if target == 'type' else len(OBJECT_KINDS))
    if init:
        reader.load_state_dict(_reader_state(init, target))
    loss_of = F.cross_entropy if target == 'type' else F.binary_cross_entropy_with_logits
    optimiser = torch.optim.AdamW(reader.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * ((len(x) + batch_size - 1) // batch_size)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, lr, total_steps=steps,
                                                   pct_start=0.1) if steps else None
    rng = torch.Generator().manual_seed(seed)
    history = []
    if epochs == 0:
        history.append({'epoch': 0, **score_reader(reader, *test, styles)})
        if progress:
            print(json.dumps(history[-1]), flush=True)
    for epoch in range(epochs):
        reader.train()
        order = torch.randperm(len(x), generator=rng)
        total = 0.0
        for i in range(0, len(x), batch_size):
            idx = order[i:i + batch_size]
            crops = torch.rot90(x[idx], int(torch.randint(4, (1,), generator=rng)), (2, 3))
            if torch.rand(1, generator=rng) < 0.5:
                crops = crops.flip(3)
            loss = loss_of(reader(crops), y[idx])
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            schedule.step()
            total += float(loss.detach()) * len(idx)
        row = {'epoch': epoch + 1, 'loss': round(total / len(x), 4)}
        if test is not None:
            row.update(score_reader(reader, *test, styles))
        history.append(row)
        if progress:
            print(json.dumps(row), flush=True)
    torch.save(reader.state_dict(), out / 'reader.pt')
    summary = {'root': str(root), 'held_out': str(held_out or ''), 'target': target,
               'rooms': len(x), 'held_out_rooms': len(test[0]) if test else 0,
               'styles': list(styles), 'init': str(init or ''), 'epochs': epochs, 'seed': seed,
               'seconds': round(time.time() - started, 1), 'history': history}
    (out / 'summary.json').write_text(json.dumps(summary, indent=1), encoding='utf-8')
    return summary


@torch.no_grad()
def score_reader(reader: RoomReader, x: torch.Tensor, y: torch.Tensor, style: torch.Tensor,
                 styles: tuple[str, ...]) -> dict[str, float]:
    """
    Score ``reader`` on labelled crops, per map style.

    The room reader: the share of rooms whose type it names right (%). The object reader
    (``y`` [N, kinds]): the share of the kinds a room holds that it sees (recall, %) and of the
    kinds it sees that the room holds (precision, %).
    """
    reader.eval()
    logits = torch.cat([reader(x[i:i + 256]) for i in range(0, len(x), 256)])
    out = {}
    for s, name in enumerate(styles):
        mine = style == s
        if not mine.any():
            continue
        if y.ndim == 1:
            right = (logits[mine].argmax(1) == y[mine]).float()
            out[f'{name}_acc_pct'] = round(100.0 * float(right.mean()), 1)
            continue
        seen, held = logits[mine] > 0, y[mine] > 0.5
        out[f'{name}_recall_pct'] = round(100.0 * float((seen & held).sum() / held.sum().clamp(
            min=1)), 1)
        out[f'{name}_precision_pct'] = round(100.0 * float((seen & held).sum() / seen.sum().clamp(
            min=1)), 1)
    return out
