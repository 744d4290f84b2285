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
Episodes as tensors: maps resized for the model, cached text features, per-turn targets.

A sample holds the map (uint8, the model's input size, and its id in the :class:`MapStore`, so
that a frozen encoder's output can be cached per map), each turn's text features (or the whole
dialog's for single-shot), and each turn's ground truth in normalised coordinates with the
target's sigma, so that the target is made after the augmentations, on the device. With the
benchmark's facts, a sample also holds each turn's consistent waypoints (normalised), for the
posterior target.
Augmentations (training only) transform the map and the ground truth together: colour jitter,
random resized crop that keeps every turn's location, and a random 180-degree rotation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.way import (  # noqa: F401 (MAP_STYLES: the styles EpisodeDataset takes)
    Episode, MAP_HEIGHT_PX, MAP_STYLES, map_to_rgb, MAP_WIDTH_PX, style_mix, WayDataset)
from dialoc_ros.model.config import Config
from dialoc_ros.model.text import pad_features, TextCache
import numpy as np
import torch
import torch.nn.functional as F


def resize_map(rgb: np.ndarray, size_hw: tuple[int, int]) -> torch.Tensor:
    """
    Resize an RGB uint8 map [rows, cols, 3] to a uint8 tensor [3, *size_hw] (area filter).

    One channel at a time: either filter treats the channels alike, and a large map's float
    copy is then a third of the whole image's (28 MB less at its peak on a 1536 x 1504 map).
    """
    source = torch.from_numpy(np.ascontiguousarray(rgb))
    mode = 'area' if source.shape[1] >= size_hw[1] else 'bilinear'
    out = torch.empty((3, *size_hw), dtype=torch.uint8)
    for c in range(3):
        x = F.interpolate(source[None, None, :, :, c].float(), size=size_hw, mode=mode)
        out[c] = x[0, 0].round().clamp(0, 255).to(torch.uint8)
    return out


def normalise(maps: torch.Tensor) -> torch.Tensor:
    """Map uint8 [B, 3, H, W] to floats in [-1, 1], as the models take them."""
    return maps.float().div(127.5).sub(1.0)


class MapStore:
    """Maps of a dataset resized to the model's input, loaded once per (scan, floor, style)."""

    def __init__(self, dataset: WayDataset, size_hw: tuple[int, int]):
        self.dataset = dataset
        self.size_hw = size_hw
        self.maps: dict[tuple[str, int, str], torch.Tensor] = {}
        self.ids: dict[tuple[str, int, str], int] = {}
        self._keys: list[tuple[str, int, str]] = []      # by number
        self._rooms: dict[tuple[str, int, str], torch.Tensor] = {}
        self.reading = None           # the model whose readers read the rooms (use_model)

    def get(self, scan: str, floor: int, style: str) -> torch.Tensor:
        """Return the map of ``scan`` at ``floor`` in ``style`` as uint8 [3, rows, cols]."""
        key = (scan, floor, style)
        if key not in self.maps:
            rgb = map_to_rgb(self.dataset.load_map(scan, floor, style))
            self.maps[key] = resize_map(rgb, self.size_hw)
            self.ids[key] = len(self.ids)
            self._keys.append(key)
        return self.maps[key]

    def use_model(self, model) -> 'MapStore':
        """Read the rooms as ``model`` takes them (its room and object readers, if any)."""
        self.reading = model
        return self

    def rooms(self, scan: str, floor: int, style: str, cell_hw: tuple[int, int]
              ) -> torch.Tensor:
        """
        Return the room facts read from that map at its own resolution (``model.room_facts``).

        int64 [4, 5 or 5 + kinds, *cell_hw], :func:`~dialoc_ros.model.room_reader.room_input`
        (with the readers of the model :meth:`use_model` gave); computed once.
        """
        from dialoc_ros.model.room_reader import readers_of, room_input

        key = (scan, floor, style)
        if key not in self._rooms:
            rgb = map_to_rgb(self.dataset.load_map(scan, floor, style))
            px_per_m = self.dataset.px_per_m(scan, floor)
            self._rooms[key] = room_input(rgb, px_per_m, cell_hw,
                                          source=str(self.dataset.map_path(scan, floor, style)),
                                          **readers_of(self.reading, rgb, px_per_m))
        return self._rooms[key]

    def id_of(self, scan: str, floor: int, style: str) -> int:
        """Return the store's number of a map it has loaded (stable for the store's life)."""
        return self.ids[(scan, floor, style)]

    def key_of(self, map_id: int) -> tuple[str, int, str]:
        """Return the (scan, floor, style) of the store's map number ``map_id``."""
        return self._keys[map_id]


@dataclass
class Sample:
    """One episode ready for a batch."""

    index: int
    map_u8: torch.Tensor             # uint8 [3, rows, cols]
    texts: list[torch.Tensor]        # per turn (or one for single-shot): [tokens, D]
    center_uv: torch.Tensor          # [T, 2] ground truth after each turn, normalised
    sigma_uv: torch.Tensor           # [T, 2] the target's sigma, normalised
    floors: list[int]                # floor given at each turn
    map_id: int = -1                 # the map's number in the MapStore
    consistent_uv: list[torch.Tensor] | None = None   # per turn [K_t, 2], with facts
    alone_uv: list[torch.Tensor] | None = None        # per turn: where its own facts hold
    rooms: torch.Tensor | None = None                 # [4 or 5, h, w] room_facts' input
    other_map_id: int = -1           # another floor's map (train.floor_weight; -1: none)
    floor_share: torch.Tensor | None = None           # [T] consistent share on the given floor


def turn_texts(episode: Episode, paraphrased: bool, max_turns: int) -> list[str]:
    """Return the last ``max_turns`` turns of ``episode`` as node-style messages."""
    return episode.turn_texts(paraphrased)[-max_turns:]


def dialog_text(turns: Sequence[str]) -> str:
    """Join turns into the single-shot text: the whole dialog with its speaker markers."""
    return '\n'.join(turns)


TEXT_FORMS = ('turns', 'dialog', 'prefixes')


def text_form_for(mode: str, multi: bool = True) -> str:
    """
    Return how a model in ``mode`` reads the dialog.

    Multi-shot models take one text per turn, or the whole dialog in one step when ``multi`` is
    False; single-shot models take the whole dialog, or every prefix of it when asked for a
    prediction per turn (recomputing from scratch at each turn).
    """
    if mode == 'single':
        return 'prefixes' if multi else 'dialog'
    return 'turns' if multi else 'dialog'


class EpisodeDataset(torch.utils.data.Dataset):
    """
    A split as samples for training or evaluation.

    ``style`` picks the map: a style of ``MAP_STYLES``, 'mixed' (floorplan or occupancy, drawn
    per sample) or 'mixed:a,b,...' (one of those styles per sample; see ``style_mix``).
    ``text_form`` is 'turns', 'dialog' or 'prefixes' (see :func:`text_form_for`). With
    ``augment`` each sample is transformed with its own seeded generator (seed, epoch, index).
    """

    def __init__(self, dataset: WayDataset, episodes: Sequence[Episode], config: Config,
                 texts: TextCache, maps: MapStore, style: str, text_form: str,
                 augment: bool = False, paraphrases: dict[str, Episode] | None = None,
                 facts: BenchmarkFacts | None = None):
        self.dataset = dataset
        self.facts = facts
        self._pixels: dict[str, dict] = {}
        self.episodes = list(episodes)
        self.config = config
        self.texts = texts
        self.maps = maps
        self.style = style
        if text_form not in TEXT_FORMS:
            raise ValueError(f'text_form {text_form!r}: expected one of {TEXT_FORMS}')
        self.text_form = text_form
        self.augment = augment
        self.paraphrases = paraphrases or {}
        self.epoch = 0
        missing = [e.episode_id for e in self.episodes if e.final is None]
        if missing:
            raise ValueError(f'episodes without ground truth cannot be used here (first: '
                             f'{missing[0]}); the test split is for submission only')

    def set_epoch(self, epoch: int) -> None:
        """Change the augmentation draws (and the map style draws) for a new epoch."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.episodes)

    def _texts(self, turns: list[str]) -> list[tuple[str, int]]:
        m = self.config.model
        if self.text_form == 'turns':
            return [(t, m.max_turn_tokens) for t in turns]
        if self.text_form == 'dialog':
            return [(dialog_text(turns), m.max_dialog_tokens)]
        return [(dialog_text(turns[:t + 1]), m.max_dialog_tokens) for t in range(len(turns))]

    def text_keys(self) -> list[tuple[str, int]]:
        """Every (text, token limit) this dataset may ask the cache for."""
        keys = []
        for e in self.episodes:
            keys += self._texts(turn_texts(e, False, self.config.train.max_turns))
            if e.episode_id in self.paraphrases:
                keys += self._texts(turn_texts(self.paraphrases[e.episode_id], True,
                                               self.config.train.max_turns))
        return keys

    def __getitem__(self, index: int) -> Sample:
        e = self.episodes[index]
        cfg = self.config.train
        rng = np.random.default_rng([cfg.seed, self.epoch, index])
        mix = style_mix(self.style)
        style = mix[0] if len(mix) == 1 else mix[int(rng.integers(len(mix)))]
        para = e.episode_id in self.paraphrases and rng.random() < cfg.paraphrase_p
        source = self.paraphrases[e.episode_id] if para else e
        turns = turn_texts(source, para, cfg.max_turns)
        first = e.num_turns - len(turns)
        locations = [e.turn_location(t) for t in range(first, e.num_turns)]
        texts = [self.texts.get(text, limit) for text, limit in self._texts(turns)]
        if self.text_form == 'dialog':
            locations = [e.final]
        px_per_m = torch.tensor([self.dataset.px_per_m(e.scan, loc.floor) for loc in locations])
        center = torch.tensor([[loc.pixel_xy[0] / MAP_WIDTH_PX, loc.pixel_xy[1] / MAP_HEIGHT_PX]
                               for loc in locations], dtype=torch.float32)
        sigma_px = cfg.sigma_m * px_per_m
        sigma = torch.stack([sigma_px / MAP_WIDTH_PX, sigma_px / MAP_HEIGHT_PX], 1).float()
        image = self.maps.get(e.scan, e.final.floor, style)
        consistent = self._consistent(e, first) if self.facts is not None else None
        alone = self._consistent(e, first, alone=True) \
            if self.facts is not None and cfg.evidence_weight > 0 else None
        if self.augment and cfg.augment:
            image, move = augment(image, center, rng, cfg.crop_scale, cfg.crop_ratio)
            center, sigma = move(center), move.scale(sigma)
            if consistent is not None:
                consistent = [move(c) for c in consistent]
            if alone is not None:
                alone = [move(c) for c in alone]
        rooms = None
        if self.config.model.room_facts:
            rooms = self.maps.rooms(e.scan, e.final.floor, style, self.config.model.cell_hw)
        other_id, share = -1, None
        if cfg.floor_weight and self.facts is not None:
            other_id, share = self._other_floor(e, first, style, rng)
        return Sample(index, image, texts, center, sigma, [loc.floor for loc in locations],
                      self.maps.id_of(e.scan, e.final.floor, style), consistent, alone, rooms,
                      other_id, share)

    def _other_floor(self, e: Episode, first: int, style: str, rng: np.random.Generator
                     ) -> tuple[int, torch.Tensor | None]:
        """
        Draw another floor of the building for the floor loss.

        Returns its map's number and, per kept turn, the share of the consistent waypoints of
        the two floors that lie on the given one (NaN where neither has any); (-1, None) in a
        building of one floor.
        """
        assert self.facts is not None
        given = e.final.floor
        others = [f for f in self.dataset.floors(e.scan) if f != given]
        if not others:
            return -1, None
        other = others[int(rng.integers(len(others)))]
        self.maps.get(e.scan, other, style)
        if self.config.model.room_facts:
            self.maps.rooms(e.scan, other, style, self.config.model.cell_hw)
        rooms = self.facts.rooms[e.scan]
        share = []
        for t in range(first, e.num_turns):
            floors = [rooms[vp].floor for vp in self.facts.turns[e.episode_id][t].consistent]
            on, off = floors.count(given), floors.count(other)
            share.append(on / (on + off) if on + off else float('nan'))
        return self.maps.id_of(e.scan, other, style), torch.tensor(share, dtype=torch.float32)

    def _consistent(self, e: Episode, first: int, alone: bool = False) -> list[torch.Tensor]:
        """
        Each kept turn's consistent waypoints on the floor given, normalised [K, 2].

        With ``alone``, the waypoints where that turn's own facts hold instead.
        """
        assert self.facts is not None
        if e.episode_id not in self.facts:
            raise ValueError(f'episode {e.episode_id} has no facts in {self.facts.root}')
        if e.scan not in self._pixels:          # read once per scan, not once per sample
            self._pixels[e.scan] = self.dataset.node_pixels(e.scan)
        pixels = self._pixels[e.scan]
        out = []
        for t in range(first, e.num_turns):
            floor = e.turn_location(t).floor
            where = self.facts.alone_on_floor if alone else self.facts.consistent_on_floor
            vps = where(e.episode_id, t, floor) or [e.turn_location(t).viewpoint]
            out.append(torch.tensor([[pixels[vp].pixel_xy[0] / MAP_WIDTH_PX,
                                      pixels[vp].pixel_xy[1] / MAP_HEIGHT_PX] for vp in vps],
                                    dtype=torch.float32))
        return out


@dataclass
class Move:
    """Where normalised map points go under an augmentation: a crop window, then a flip."""

    origin: torch.Tensor = torch.zeros(2)
    size: torch.Tensor = torch.ones(2)
    flipped: bool = False

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Move points [..., 2] (u, v)."""
        points = (points - self.origin) / self.size
        return 1.0 - points if self.flipped else points

    def scale(self, lengths: torch.Tensor) -> torch.Tensor:
        """Scale lengths [..., 2] (sigmas) with the crop."""
        return lengths / self.size


def augment(image: torch.Tensor, keep: torch.Tensor, rng: np.random.Generator,
            scale: tuple[float, float], ratio: tuple[float, float]
            ) -> tuple[torch.Tensor, Move]:
    """
    Colour jitter, a resized crop that keeps every ``keep`` point, a 180-degree rotation.

    ``keep`` [T, 2] (the ground truth, normalised) must stay inside the crop. Returns the new
    image and the :class:`Move` that takes normalised points of the old map to the new one.
    """
    _, rows, cols = image.shape
    move = Move()
    for _ in range(10):
        area = rng.uniform(*scale)
        aspect = rng.uniform(*ratio)
        if rng.random() < 0.5:
            aspect = 1.0 / aspect
        w = min(1.0, float(np.sqrt(area * aspect)))
        h = min(1.0, float(np.sqrt(area / aspect)))
        u0 = rng.uniform(0.0, 1.0 - w)
        v0 = rng.uniform(0.0, 1.0 - h)
        inside = ((keep[:, 0] >= u0) & (keep[:, 0] <= u0 + w) &
                  (keep[:, 1] >= v0) & (keep[:, 1] <= v0 + h)).all()
        if inside:
            c0, c1 = int(round(u0 * cols)), int(round((u0 + w) * cols))
            r0, r1 = int(round(v0 * rows)), int(round((v0 + h) * rows))
            c1, r1 = max(c1, c0 + 1), max(r1, r0 + 1)
            crop = image[:, r0:r1, c0:c1][None].float()
            image = F.interpolate(crop, size=(rows, cols), mode='bilinear',
                                  align_corners=False)[0].round().clamp(0, 255).to(torch.uint8)
            move = Move(torch.tensor([c0 / cols, r0 / rows]),
                        torch.tensor([(c1 - c0) / cols, (r1 - r0) / rows]))
            break
    if rng.random() < 0.5:
        image = image.flip(1, 2)
        move.flipped = True
    return colour_jitter(image, rng), move


def colour_jitter(image: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """Jitter a uint8 map [3, rows, cols]: per-channel gain, contrast and brightness."""
    gain = torch.tensor(rng.uniform(0.8, 1.2, size=3), dtype=torch.float32)[:, None, None]
    contrast = float(rng.uniform(0.8, 1.2))
    x = image.float()
    mean = x.mean()
    x = ((x - mean) * contrast + mean) * gain * float(rng.uniform(0.85, 1.15))
    return x.round().clamp(0, 255).to(torch.uint8)


@dataclass
class Batch:
    """A collated batch; ``texts`` [B, T, N, D] with ``text_masks`` [B, T, N]."""

    index: torch.Tensor
    maps: torch.Tensor
    texts: torch.Tensor
    text_masks: torch.Tensor
    num_turns: torch.Tensor
    center_uv: torch.Tensor          # [B, T, 2]
    sigma_uv: torch.Tensor           # [B, T, 2]
    map_ids: torch.Tensor            # [B] the maps' numbers in the MapStore
    consistent_uv: torch.Tensor      # [B, T, K, 2] consistent waypoints (K = 0 without facts)
    consistent_mask: torch.Tensor    # [B, T, K]
    alone_uv: torch.Tensor           # [B, T, K', 2] where each turn alone holds (K' = 0: none)
    alone_mask: torch.Tensor         # [B, T, K']
    rooms: torch.Tensor              # [B, 4 or 5, h, w] room_facts' input ([B, 0]: none)
    other_map_ids: torch.Tensor      # [B] another floor's map for the floor loss (-1: none)
    floor_share: torch.Tensor        # [B, T] consistent share on the given floor (NaN: none)

    def to(self, device: torch.device) -> 'Batch':
        """Move every tensor to ``device``."""
        return Batch(*(getattr(self, f).to(device) for f in self.__dataclass_fields__))


def collate(samples: Sequence[Sample]) -> Batch:
    """Pad turns and tokens; a padded turn gets one unmasked zero token."""
    turns = max(len(s.texts) for s in samples)
    flat = [s.texts[t] if t < len(s.texts) else s.texts[0][:0]
            for s in samples for t in range(turns)]
    feats, mask = pad_features(flat)
    n, d = feats.shape[1], feats.shape[2]
    texts = feats.view(len(samples), turns, n, d)
    masks = mask.view(len(samples), turns, n)
    empty = ~masks.any(-1)
    masks[..., 0] |= empty
    center = torch.full((len(samples), turns, 2), 0.5)
    sigma = torch.full((len(samples), turns, 2), 0.1)
    share = torch.full((len(samples), turns), float('nan'))
    for i, s in enumerate(samples):
        center[i, :len(s.texts)] = s.center_uv
        sigma[i, :len(s.texts)] = s.sigma_uv
        if s.floor_share is not None:
            share[i, :len(s.floor_share)] = s.floor_share
    return Batch(torch.tensor([s.index for s in samples]),
                 torch.stack([s.map_u8 for s in samples]),
                 texts, masks, torch.tensor([len(s.texts) for s in samples]), center, sigma,
                 torch.tensor([s.map_id for s in samples]),
                 *_pad_points([s.consistent_uv for s in samples], turns),
                 *_pad_points([s.alone_uv for s in samples], turns),
                 torch.stack([s.rooms for s in samples]) if samples[0].rooms is not None
                 else torch.zeros(len(samples), 0, dtype=torch.int64),
                 torch.tensor([s.other_map_id for s in samples]), share)


def _pad_points(per_sample: Sequence[list[torch.Tensor] | None], turns: int
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Pad each sample's per-turn point sets to [B, turns, K, 2] with a mask [B, turns, K]."""
    k = max((len(c) for sets in per_sample for c in (sets or [])), default=0)
    points = torch.zeros(len(per_sample), turns, k, 2)
    mask = torch.zeros(len(per_sample), turns, k, dtype=torch.bool)
    for i, sets in enumerate(per_sample):
        for t, c in enumerate(sets or []):
            points[i, t, :len(c)] = c
            mask[i, t, :len(c)] = True
    return points, mask


class TurnBuckets(torch.utils.data.Sampler):
    """
    Batches of episodes with the same number of kept turns, in a seeded random order.

    Episodes are shuffled, cut into chunks of ``chunk`` batches, sorted by turn count within a
    chunk and cut into batches; the batches are then shuffled. Every episode is in one batch
    per epoch (the last of a length may be short).
    """

    def __init__(self, lengths: Sequence[int], batch_size: int, seed: int, chunk: int = 64):
        self.lengths = np.asarray(lengths)
        self.batch_size, self.seed, self.chunk = batch_size, seed, chunk
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Draw another order for ``epoch``."""
        self.epoch = epoch

    def _batches(self) -> list[list[int]]:
        rng = np.random.default_rng([self.seed, self.epoch, 7])
        order = rng.permutation(len(self.lengths))
        size = self.batch_size * self.chunk
        batches = []
        for start in range(0, len(order), size):
            part = order[start:start + size]
            part = part[np.argsort(self.lengths[part], kind='stable')]
            for length in np.unique(self.lengths[part]):
                same = part[self.lengths[part] == length]
                batches += [same[i:i + self.batch_size].tolist()
                            for i in range(0, len(same), self.batch_size)]
        return [batches[i] for i in rng.permutation(len(batches))]

    def __iter__(self):
        return iter(self._batches())

    def __len__(self) -> int:
        return len(self._batches())
