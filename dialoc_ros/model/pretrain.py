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
Map-only pre-training of DiaLoc's ViT on extra synthetic buildings.

The paper fine-tunes a ViT pre-trained on ImageNet-21k, and its ablation found that encoder
mattered most. No such weights exist on this machine, so this is the nearest thing the project
can make: the generator draws buildings that no benchmark holds (no dialogs, only maps), renders
each floor in both styles, and labels every cell of the heatmap grid (4G x 4G', 56 x 56 at 224)
with what the generator put there: the room type, the furniture kind, and its colour. The ViT
and a linear read-out per token (its 4 x 4 cells times the classes) learn the three labels with
cross-entropy. The colour is not learnt from occupancy maps (they hold none) nor where there is
no furniture. ``--facts true`` adds what a dialog says of a room and a spot (its window, its
number of doors, corner, between or middle; ``map_labels.room_fact_labels``), and ``--init CK``
starts from a checkpoint's ViT instead of random weights.

``dialoc pretrain --preset tiny-cpu --out DIR`` writes ``DIR/vit.pt`` after every epoch (the
ViT's state dict, stem included), which ``dialoc train --set model.vit_weights=DIR/vit.pt``
loads, and ``DIR/log.jsonl`` (loss and held-out accuracies per epoch; with the detail branch,
the mean |weight| the stem gives its colour and its detail inputs). ``--detail-open S`` starts
the latter at random, S times the spread of the former, instead of at zero.
"""

from __future__ import annotations

from dataclasses import asdict, replace
import json
import math
from pathlib import Path
import time
from typing import Any

from dialoc_ros.data.synth.buildings import make_building, scan_name
from dialoc_ros.data.synth.render import render_floorplan, render_occupancy
from dialoc_ros.data.way import map_to_rgb
from dialoc_ros.model.base import bf16_autocast
from dialoc_ros.model.config import ModelConfig, PretrainConfig
from dialoc_ros.model.data import colour_jitter, normalise, resize_map
from dialoc_ros.model.dialoc import build_vit, DetailStem
from dialoc_ros.model.map_labels import cell_grid, cell_labels, CellReadout, FACT_SIZES, IGNORE, \
    LABEL_SIZES, map_fact_loss, pretrain_loss
from dialoc_ros.model.saving import write_atomic
from dialoc_ros.model.train import warmup_cosine
import numpy as np
import torch
from torch import nn

# The generator's stream for pre-training buildings; the benchmark's buildings use 0.
_STREAM = 100
# What makes one DiaLoc's ViT weights fit another's; the input size may differ
# (``config.INPUT_FIELDS``: ``load_vit_weights`` resamples the position embeddings).
VIT_FIELDS = ('vit', 'vit_depth', 'vit_stem')


def make_maps(config: PretrainConfig, input_hw: tuple[int, int], grid_hw: tuple[int, int],
              first: int, count: int) -> tuple[torch.Tensor, torch.Tensor]:
    """
    Render buildings ``first`` .. ``first + count - 1`` of the pre-training stream.

    Every floor comes in both styles: uint8 maps [K, 3, *input_hw] and int64 labels
    [K, 3, *grid_hw] (with ``config.facts``, [K, 6, ...]: the room facts after them), the
    occupancy maps' colours set to ``IGNORE``.
    """
    # Filled in place: keeping each small result among the renders' large freed buffers
    # fragmented the heap (24 GB resident for 1500 buildings, where the maps take 1 GB).
    maps = torch.empty(4 * count, 3, *input_hw, dtype=torch.uint8)
    labels = torch.empty(4 * count, 6 if config.facts else 3, *grid_hw, dtype=torch.int64)
    k = 0
    for index in range(first, first + count):
        rng = np.random.default_rng([config.seed, _STREAM, index])
        name = scan_name(rng)
        building = make_building(rng, name, 2 if rng.random() < config.two_floor_share else 1)
        for floor in building.floors:
            label = torch.from_numpy(cell_labels(building, floor, grid_hw, config.facts))
            for render in (render_floorplan, render_occupancy):
                maps[k] = resize_map(map_to_rgb(render(building, floor)), input_hw)
                labels[k] = label
                k += 1
            labels[k - 1, 2] = IGNORE                     # the occupancy map has no colours
    return maps[:k].clone(), labels[:k].clone()


class MapPretrainer(nn.Module):
    """The DiaLoc ViT and a linear read-out of each token's 4 x 4 cells, for three labels."""

    def __init__(self, model: ModelConfig, facts: bool = False):
        super().__init__()
        self.vit = build_vit(model)
        self.sizes = LABEL_SIZES + (FACT_SIZES if facts else ())
        self.readout = CellReadout(self.vit.embed_dim, self.sizes)

    def forward(self, maps: torch.Tensor) -> list[torch.Tensor]:
        """Logits [B, classes, 4G, 4G'] for room type, furniture kind and colour (and facts)."""
        tokens = self.vit.forward_features(maps)[:, self.vit.num_prefix_tokens:]
        return self.readout(tokens, self.vit.patch_embed.grid_size)


@torch.no_grad()
def held_out_accuracy(model: MapPretrainer, maps: torch.Tensor, labels: torch.Tensor,
                      batch_size: int) -> dict[str, float]:
    """
    Cell accuracy (%) of room type, of furniture kind on furniture cells, and of colour.

    With the room facts, also the window's, the doors' and (outside the hallway) the
    position's accuracy on the cells inside rooms, each with the share of its commonest class
    there (``*_majority_pct``), which a read-out that ignores the map would score.
    """
    model.eval()
    n = labels.shape[1]
    hits, counts = np.zeros(n), np.zeros(n)
    classes = [np.zeros(size) for size in model.sizes]
    for i in range(0, len(maps), batch_size):
        lab = labels[i:i + batch_size]
        preds = [x.argmax(1) for x in model(normalise(maps[i:i + batch_size]))]
        furniture, rooms = lab[:, 1] > 0, lab[:, 0] > 0
        where = [torch.ones_like(furniture), furniture, furniture & (lab[:, 2] != IGNORE)]
        if n == 6:
            where += [rooms, rooms, rooms & (lab[:, 5] != 1)]        # class 1: the hallway
        for k in range(n):
            hits[k] += int(((preds[k] == lab[:, k]) & where[k]).sum())
            counts[k] += int(where[k].sum())
            classes[k] += np.bincount(lab[:, k][where[k]].numpy(), minlength=model.sizes[k])
    model.train()
    acc = 100.0 * hits / np.maximum(counts, 1)
    names = ('room', 'furniture', 'colour', 'window', 'doors', 'position')[:n]
    out = {f'{name}_pct': round(float(acc[k]), 2) for k, name in enumerate(names)}
    for k in range(3, n):
        out[f'{names[k]}_majority_pct'] = round(100.0 * float(classes[k].max())
                                                / max(1.0, float(classes[k].sum())), 2)
    return out


# Settings a resumed pre-training may change: the schedule's length and the threads.
_RESUMABLE = ('epochs', 'threads')


def _resume_state(out: Path, model: ModelConfig, config: PretrainConfig) -> dict[str, Any]:
    """
    Read ``out/state.pt`` for ``--resume``, after checking ``out/config.json`` matches the run.

    Only ``epochs`` and ``threads`` may differ (a longer cosine restarts at its own step's rate,
    as ``dialoc train --resume`` does). A missing state or another setting is a ValueError.
    """
    state, written = out / 'state.pt', out / 'config.json'
    if not state.is_file() or not written.is_file():
        raise ValueError(f'pretrain --resume: {state} not found; start the run without --resume')
    saved = json.loads(written.read_text())
    now = json.loads(json.dumps({'model': asdict(model), 'pretrain': asdict(config)}))
    differ = [f'{part}.{k}={saved[part].get(k)!r}, not {v!r}'
              for part in ('model', 'pretrain') for k, v in now[part].items()
              if saved[part].get(k) != v and not (part == 'pretrain' and k in _RESUMABLE)]
    if differ:
        raise ValueError(f'pretrain --resume: {written} was written with {differ[0]}; resume '
                         'it with the settings it was started with')
    return torch.load(state, weights_only=False)


def pretrain(model: ModelConfig, config: PretrainConfig, out: Path | str,
             progress: bool = True, resume: bool = False) -> dict[str, Any]:
    """
    Pre-train the ViT of ``model`` on maps of new buildings into ``out``; return a summary.

    After every epoch ``out/state.pt`` holds the whole run's state (ViT, read-out, optimiser,
    schedule, random streams); ``resume`` goes on from it, so a stopped run and one that was
    never stopped write the same weights.
    """
    from tqdm import tqdm

    if model.arch != 'dialoc':
        raise ValueError(f'pretrain: model.arch is {model.arch!r}; only DiaLoc has a ViT')
    out = Path(out)
    state = _resume_state(out, model, config) if resume else None
    out.mkdir(parents=True, exist_ok=True)
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    start = time.time()
    vit_model = model
    if config.init:          # a checkpoint's ViT of this variant: model.vit_weights loads it
        from dialoc_ros.model import checkpoint

        path = checkpoint.resolve(config.init)
        saved = checkpoint.config_of(path).model
        differ = [f'{k}: {getattr(saved, k)!r} vs {getattr(model, k)!r}'
                  for k in VIT_FIELDS if getattr(saved, k) != getattr(model, k)]
        if saved.arch != 'dialoc' or differ:
            raise checkpoint.CheckpointError(
                f'checkpoint {path}: its map encoder is not this ViT '
                f'({"; ".join(differ) or "arch: " + saved.arch}; checkpoint vs preset)')
        vit_model = replace(model, vit_weights=str(path))
    net = MapPretrainer(vit_model, config.facts)
    stem = net.vit.patch_embed.proj
    if not isinstance(stem, DetailStem):
        if config.detail_open:
            raise ValueError('pretrain: detail_open needs the detail branch (model.map_detail=2, '
                             f'model.vit_stem=conv); this model has map_detail={model.map_detail}')
        stem = None
    elif config.detail_open:
        stem.open_branch(config.detail_open)
    grid = cell_grid(net.vit)
    train_maps, train_labels = make_maps(config, model.input_hw, grid, config.held_out,
                                         config.buildings - config.held_out)
    test_maps, test_labels = make_maps(config, model.input_hw, grid, 0, config.held_out)
    render_s = time.time() - start
    (out / 'config.json').write_text(json.dumps(
        {'model': asdict(model), 'pretrain': asdict(config)}, indent=1) + '\n')

    steps = config.epochs * math.ceil(len(train_maps) / config.batch_size)
    optim = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(optim, warmup_cosine(config.warmup_steps, steps))
    rng = np.random.default_rng(config.seed)
    first, record, kept = 1, {}, []
    if state is not None:
        net.load_state_dict(state['net'])
        optim.load_state_dict(state['optimizer'])
        sched.load_state_dict(state['scheduler'])
        rng.bit_generator.state = state['rng']
        torch.set_rng_state(state['torch_rng'])
        first, record = state['epoch'] + 1, state['record']
        if (out / 'log.jsonl').is_file():   # the epochs the state holds (one stopped mid-save)
            kept = [line for line in (out / 'log.jsonl').read_text().splitlines()
                    if line.strip() and json.loads(line)['epoch'] < first]
    log = (out / 'log.jsonl').open('w', encoding='utf-8')
    log.writelines(line + '\n' for line in kept)
    for epoch in range(first, config.epochs + 1):
        t0 = time.time()
        order = torch.from_numpy(rng.permutation(len(train_maps)))
        total, batches = 0.0, 0
        bar = tqdm(range(0, len(order), config.batch_size), desc=f'pretrain {epoch}',
                   disable=not progress, leave=False)
        for i in bar:
            idx = order[i:i + config.batch_size]
            maps, labels = train_maps[idx].clone(), train_labels[idx].clone()
            for k in range(len(idx)):
                if rng.random() < 0.5:                    # the 180-degree rotation
                    maps[k], labels[k] = maps[k].flip(1, 2), labels[k].flip(1, 2)
                maps[k] = colour_jitter(maps[k], rng)
            with bf16_autocast(config.bf16, torch.device('cpu')):
                logits = net(normalise(maps))
                loss = map_fact_loss(logits, labels) if config.facts else \
                    pretrain_loss(logits, labels)
            optim.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            optim.step()
            sched.step()
            total, batches = total + float(loss.detach()), batches + 1
            bar.set_postfix(loss=f'{total / batches:.3f}')
        record = {'epoch': epoch, 'loss': round(total / batches, 5),
                  'held_out': held_out_accuracy(net, test_maps, test_labels, config.batch_size),
                  'epoch_seconds': round(time.time() - t0, 1)}
        if stem is not None:      # how far the detail branch is used: mean |w| in the stem
            record['stem_weights'] = stem.opening()
        log.write(json.dumps(record) + '\n')
        log.flush()
        write_atomic(out / 'vit.pt', net.vit.state_dict())     # a stopped run keeps its last
        write_atomic(out / 'state.pt', {
            'net': net.state_dict(), 'optimizer': optim.state_dict(),
            'scheduler': sched.state_dict(), 'rng': rng.bit_generator.state,
            'torch_rng': torch.get_rng_state(), 'epoch': epoch, 'record': record})
        if progress:
            print(f'epoch {epoch}: loss {record["loss"]:.4f}, held out {record["held_out"]}')
    log.close()
    summary = {'maps': len(train_maps), 'held_out_maps': len(test_maps),
               'render_seconds': round(render_s, 1),
               'seconds': round(time.time() - start, 1), 'final': record,
               'weights': str(out / 'vit.pt')}
    (out / 'summary.json').write_text(json.dumps(summary, indent=1) + '\n')
    return summary


def config_from_args(values: dict[str, Any]) -> PretrainConfig:
    """Build a :class:`PretrainConfig` from the values given (None keeps the default)."""
    return replace(PretrainConfig(), **{k: v for k, v in values.items() if v is not None})
