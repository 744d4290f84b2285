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
Per-cell labels of a synthetic floor and the read-out that learns them from the map encoder.

The generator knows what it drew in every cell of a floor's map: the room type, the furniture
and its colour (:func:`floor_labels`), and what a dialog can say about the room and the spot,
whether the room has a window, its number of doors, and whether the spot is in a corner or in
the middle (:func:`room_fact_labels`). ``dialoc pretrain`` teaches the ViT the first three (all
six with ``--facts true``) on maps of extra buildings; ``train.map_aux_weight`` keeps all six
as an auxiliary loss while the localizer trains, on the training root's maps
(:class:`MapFactTargets`). The labels live on the heatmap grid (4 x 4 cells per ViT token),
which :class:`CellReadout` predicts linearly from the tokens.
"""

from __future__ import annotations

from dialoc_ros.data.rooms import place_of
from dialoc_ros.data.synth.buildings import Building, Floor, is_corridor, KINDS, ROOM_FURNITURE
from dialoc_ros.data.way import MAP_HEIGHT_PX, MAP_STYLE_TABLE, MAP_WIDTH_PX
import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

ROOM_CLASSES = ('outside',) + tuple(sorted(ROOM_FURNITURE))
ITEM_CLASSES = ('none',) + tuple(sorted(KINDS))
COLOUR_CLASSES = ('none',) + tuple(sorted({c for k in KINDS.values() for c in k.colours}))
# What a turn says about the room and the spot, as per-cell labels (room_fact_labels):
# whether the room has a window, its doors, and where in it the cell lies (dialogs.py's rule).
WINDOW_CLASSES = ('outside', 'no window', 'window')
DOOR_CLASSES = ('outside', '1 door', '2 doors', '3 doors', '4+ doors')
POSITION_CLASSES = ('outside', 'hallway', 'corner', 'between', 'middle')
LABEL_SIZES = (len(ROOM_CLASSES), len(ITEM_CLASSES), len(COLOUR_CLASSES))
FACT_SIZES = (len(WINDOW_CLASSES), len(DOOR_CLASSES), len(POSITION_CLASSES))
IGNORE = -1


def cell_grid(vit: nn.Module) -> tuple[int, int]:
    """Return the label grid (rows, cols) of a ViT's token grid: 4 x 4 cells per token."""
    return tuple(4 * g for g in vit.patch_embed.grid_size)


def _cell_centres(building: Building, grid_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Return x and y [rows, cols] in metres of the cell centres of a grid over the map."""
    rows, cols = grid_hw
    y = (np.arange(rows) + 0.5) * (MAP_HEIGHT_PX / rows) / building.px_per_m
    x = (np.arange(cols) + 0.5) * (MAP_WIDTH_PX / cols) / building.px_per_m
    return np.meshgrid(x, y)


def _inside(rect, xx: np.ndarray, yy: np.ndarray) -> np.ndarray:
    """Return which of the points (xx, yy) lie in ``rect``."""
    return (xx >= rect.x0) & (xx < rect.x1) & (yy >= rect.y0) & (yy < rect.y1)


def floor_labels(building: Building, floor: Floor, grid_hw: tuple[int, int]) -> np.ndarray:
    """
    Label the cell centres of a ``grid_hw`` grid over the 700 x 1200 map of ``floor``.

    Returns int64 [3, rows, cols]: room type (``ROOM_CLASSES``), furniture kind
    (``ITEM_CLASSES``) and its colour (``COLOUR_CLASSES``). Furniture stands on rugs, as drawn.
    """
    xx, yy = _cell_centres(building, grid_hw)
    labels = np.zeros((3, *grid_hw), np.int64)
    for room in floor.rooms:            # another family's room types are not classes
        labels[0][_inside(room.rect, xx, yy)] = ROOM_CLASSES.index(room.room_type) \
            if room.room_type in ROOM_CLASSES else IGNORE
    for room in floor.rooms:
        for item in sorted(room.items, key=lambda i: i.obstacle):
            cells = _inside(item.rect, xx, yy)
            labels[1][cells] = ITEM_CLASSES.index(item.kind)
            labels[2][cells] = COLOUR_CLASSES.index(item.colour)
    return labels


def room_fact_labels(building: Building, floor: Floor, grid_hw: tuple[int, int]) -> np.ndarray:
    """
    Label the cell centres of a ``grid_hw`` grid over ``floor``'s map with its rooms' facts.

    Returns int64 [3, rows, cols]: the room's window (``WINDOW_CLASSES``), its number of doors
    (``DOOR_CLASSES``), and the cell's place in it (``POSITION_CLASSES``): corner, between or
    middle by the distances to the room's walls, as the dialogs' ``corner`` and ``middle``
    facts use them; every hallway cell is ``hallway``.
    """
    xx, yy = _cell_centres(building, grid_hw)
    labels = np.zeros((3, *grid_hw), np.int64)
    windowed = {w.room for w in floor.windows}
    for room in floor.rooms:
        r = room.rect
        cells = _inside(r, xx, yy)
        labels[0][cells] = 2 if room.index in windowed else 1
        labels[1][cells] = min(len(floor.doors_of(room.index)), len(DOOR_CLASSES) - 1)
        walls = np.sort(np.stack([xx - r.x0, r.x1 - xx, yy - r.y0, r.y1 - yy]), axis=0)
        labels[2][cells] = 1 if is_corridor(room.room_type) else place_of(walls)[cells]
    return labels


def cell_labels(building: Building, floor: Floor, grid_hw: tuple[int, int],
                facts: bool) -> np.ndarray:
    """:func:`floor_labels`, then with ``facts`` :func:`room_fact_labels`: [3 or 6, ...]."""
    labels = floor_labels(building, floor, grid_hw)
    if not facts:
        return labels
    return np.concatenate([labels, room_fact_labels(building, floor, grid_hw)])


class CellReadout(nn.Module):
    """A linear read-out of each ViT token's 4 x 4 heatmap cells: logits for several labels."""

    def __init__(self, dim: int, sizes: tuple[int, ...]):
        super().__init__()
        self.sizes = tuple(sizes)
        self.linear = nn.Linear(dim, 16 * sum(self.sizes))

    def forward(self, tokens: torch.Tensor, grid: tuple[int, int]) -> list[torch.Tensor]:
        """Tokens [B, G * G', dim] to one logits tensor [B, classes, 4G, 4G'] per label."""
        x = self.linear(tokens).transpose(1, 2).reshape(len(tokens), -1, *grid)
        return list(F.pixel_shuffle(x, 4).split(self.sizes, dim=1))


class CellWriter(nn.Module):
    """
    The read-out turned round: labels of each token's 4 x 4 cells written into the token.

    For ``train.oracle_map_facts``, a diagnostic: the labels are one-hot per label (an
    ``IGNORE`` cell writes nothing), pixel-unshuffled to the token grid and mapped linearly to
    the token width. The map starts at zero, so a model given it starts as it was.
    """

    def __init__(self, dim: int, sizes: tuple[int, ...]):
        super().__init__()
        self.sizes = tuple(sizes)
        self.linear = nn.Linear(16 * sum(self.sizes), dim)
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, labels: torch.Tensor) -> torch.Tensor:
        """Labels int64 [B, len(sizes), 4G, 4G'] to token additions [B, G * G', dim]."""
        hot = torch.cat([F.one_hot(x.clamp(min=0), n).masked_fill((x < 0)[..., None], 0)
                         for x, n in zip(labels.unbind(1), self.sizes)], dim=-1)
        grid = F.pixel_unshuffle(hot.permute(0, 3, 1, 2).float(), 4)   # [B, 16 C, G, G']
        return self.linear(grid.flatten(2).transpose(1, 2))


def pretrain_loss(logits: list[torch.Tensor], labels: torch.Tensor) -> torch.Tensor:
    """Sum of the three cross-entropies; colour only where there is furniture."""
    colour = labels[:, 2].masked_fill(labels[:, 1] == 0, IGNORE)
    targets = (labels[:, 0], labels[:, 1], colour)
    # A term with no cell to learn from (a batch of occupancy maps has no colour) adds 0.
    return sum(F.cross_entropy(x.float(), t, ignore_index=IGNORE) if (t != IGNORE).any()
               else x.sum() * 0.0 for x, t in zip(logits, targets))


def map_fact_loss(logits: list[torch.Tensor], labels: torch.Tensor) -> torch.Tensor:
    """
    :func:`pretrain_loss` on the first three labels plus the cross-entropies of the room facts.

    ``labels`` [B, 6, H, W]: :func:`floor_labels` then :func:`room_fact_labels`; ``IGNORE``
    cells add nothing.
    """
    facts = sum(F.cross_entropy(x.float(), labels[:, 3 + k], ignore_index=IGNORE)
                for k, x in enumerate(logits[3:]))
    return pretrain_loss(logits[:3], labels[:, :3]) + facts


class MapFactTargets:
    """
    The six per-cell labels of the maps a training run loads, for ``train.map_aux_weight``.

    The buildings of the synthetic root are made again from its ``summary.json`` (as the
    simulated observer does, refusing a root another generator version wrote). A map is named
    by its number in the run's :class:`~dialoc_ros.model.data.MapStore`; its labels are
    :func:`floor_labels` then :func:`room_fact_labels`, with the colour ignored on occupancy
    maps, computed once per map.
    """

    def __init__(self, root, store, grid_hw: tuple[int, int]):
        from dialoc_ros.data.synth.observer import load_scenes

        self.scenes = load_scenes(root)
        self.store, self.grid_hw = store, tuple(grid_hw)
        self._labels: dict[int, torch.Tensor] = {}

    def __call__(self, map_ids: torch.Tensor) -> torch.Tensor:
        """Labels int64 [B, 6, *grid_hw] of the store's maps ``map_ids`` [B]."""
        out = []
        for i in map_ids.tolist():
            if i not in self._labels:
                scan, level, style = self.store.key_of(i)
                building = self.scenes[scan].building
                floor = next(f for f in building.floors if f.level == level)
                labels = cell_labels(building, floor, self.grid_hw, facts=True)
                if not MAP_STYLE_TABLE[style].colour:      # occupancy, grey, mono, slam
                    labels[2] = IGNORE
                self._labels[i] = torch.from_numpy(labels)
            out.append(self._labels[i])
        return torch.stack(out)


class RoomWriter(CellWriter):
    """
    ``model.room_facts``: the room facts parsed from the map (``room_reader.room_input``).

    A :class:`CellWriter` on the three room-fact labels (``FACT_SIZES``); it starts at zero, so
    a model that gains it starts as it was.
    """

    def __init__(self, dim: int):
        super().__init__(dim, FACT_SIZES)

    def forward(self, rooms: torch.Tensor) -> torch.Tensor:
        """``room_input``'s output [B, 4, 4G, 4G'] to token additions [B, G * G', dim]."""
        return super().forward(rooms[:, :len(FACT_SIZES)])


class RoomPool(nn.Module):
    """
    ``model.room_pool``: every token is also handed the mean of the tokens of its room.

    A token's room is the commonest room number among its 4 x 4 cells (``room_input``'s
    fourth channel; a token whose cells lie mostly outside is in no room and gets nothing). What
    the ViT sees anywhere in a room (a bed, a stove, a window on its wall) then reaches every
    cell of that room. The mean goes through a linear layer that starts at zero.
    """

    def __init__(self, dim: int):
        super().__init__()
        self.linear = nn.Linear(dim, dim)
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, tokens: torch.Tensor, rooms: torch.Tensor) -> torch.Tensor:
        """Tokens [B, G * G', C] and ``room_input``'s output [B, 4, 4G, 4G'] to additions."""
        ids = rooms[:, len(FACT_SIZES)].clamp(min=0)
        n = int(ids.max()) + 1
        counts = F.pixel_unshuffle(F.one_hot(ids, n).permute(0, 3, 1, 2).float(), 4)
        counts = counts.view(len(ids), n, 16, -1).sum(2)            # [B, rooms, G * G']
        member = F.one_hot(counts.argmax(1), n)[..., 1:].to(tokens.dtype)   # [B, M, rooms]
        mean = member.transpose(1, 2) @ tokens / member.sum(1)[..., None].clamp(min=1)
        return self.linear(member @ mean)
