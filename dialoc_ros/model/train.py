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
Training, top to bottom: data, model, optimiser, the epoch loop, validation, checkpoints.

Run it as ``dialoc train --preset tiny-cpu --data ROOT --out RUN`` or, on several processes,
``torchrun --nproc_per_node 2 -m dialoc_ros.cli train --preset tiny-cpu --data ROOT --out RUN``
(DistributedDataParallel: gloo on the CPU, NCCL on GPUs). The run folder gets ``config.json``,
``log.jsonl`` (one line per epoch: losses, validation metrics, time), ``best.pt`` (selected on
``train.select_split`` by ``train.select_metric``) and ``last.pt`` (for ``--resume``).
"""

from __future__ import annotations

from dataclasses import replace
import json
import math
import os
from pathlib import Path
import time
from typing import Any

from dialoc_ros.data.facts import BenchmarkFacts, FactsMissing
from dialoc_ros.data.way import style_mix, WayDataset, WayFormatError
from dialoc_ros.model import checkpoint
from dialoc_ros.model.base import bf16_autocast, TurnByTurn
from dialoc_ros.model.config import Config, INPUT_FIELDS
from dialoc_ros.model.data import (
    Batch, collate, EpisodeDataset, MapStore, normalise, text_form_for, TurnBuckets)
from dialoc_ros.model.evaluate import build_eval_data, handed, predict, score_beliefs
from dialoc_ros.model.factory import build_model
from dialoc_ros.model.losses import belief_target, dialoc_loss, floor_loss
from dialoc_ros.model.map_labels import cell_grid, CellReadout, CellWriter, FACT_SIZES, \
    LABEL_SIZES, map_fact_loss, MapFactTargets
from dialoc_ros.model.text import text_cache_dir, TextCache, TextEncoder
from dialoc_ros.model.turn_facts import TurnFactVectors, TurnFactWriter
import torch
import torch.distributed as dist


def pick_device(name: str) -> torch.device:
    """Resolve 'auto', 'cpu' or 'cuda[:N]' to a device."""
    if name == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    if name.startswith('cuda') and not torch.cuda.is_available():
        raise ValueError(f'device {name!r}: CUDA is not available on this machine')
    return torch.device(name)


def _selection_score(metrics: dict[str, Any], name: str) -> float:
    final = metrics['final']
    if name == 'le':
        return -final['le_m']
    return final['acc_pct']['5' if name == 'acc5' else '0']


def warmup_cosine(warmup: int, total: int):
    """Make the per-step learning-rate factor: a linear warm-up, then a cosine to 0."""
    def f(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        progress = (step - warmup) / max(1, total - warmup)
        return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))
    return f


def param_groups(model: TurnByTurn, lr: float, encoder_lr_scale: float,
                 room_head_lr_scale: float = 1.0) -> list[dict[str, Any]]:
    """
    Split the trainable weights into optimiser groups by ``train.encoder_lr_scale``.

    At 1 there is one group. Between 0 and 1 the map encoder gets its own group at
    ``lr * encoder_lr_scale``. At 0 the encoder is frozen: its weights stop requiring
    gradients, so the backward pass skips it and gradient clipping leaves it out. A
    ``model.room_head`` model's room gate gets a group of its own at ``lr *
    room_head_lr_scale`` when that is not 1 (``train.room_head_lr_scale``).
    """
    if encoder_lr_scale == 0.0:
        model.map_encoder().requires_grad_(False)
    params = [p for p in model.parameters() if p.requires_grad]
    gate = getattr(model, 'room_gate', None)
    own: list[dict[str, Any]] = []
    if gate is not None and room_head_lr_scale != 1.0:
        ids = {id(p) for p in gate.parameters()}
        params = [p for p in params if id(p) not in ids]
        own = [{'params': list(gate.parameters()), 'lr': lr * room_head_lr_scale}]
    if not 0.0 < encoder_lr_scale < 1.0:
        return [{'params': params}] + own
    encoder = {id(p) for p in model.map_encoder().parameters()}
    return [{'params': [p for p in params if id(p) not in encoder]},
            {'params': [p for p in params if id(p) in encoder], 'lr': lr * encoder_lr_scale}
            ] + own


def _init_from(model: TurnByTurn, path: str, config: Config) -> bool:
    """
    Load ``train.init``'s weights: the same architecture, or DiaLoc with fewer fusion blocks.

    A shallower DiaLoc grows into this one with its extra blocks starting as the identity
    (``DiaLoc.load_shallower``); a DiaLoc-e without ``model.plain_map`` gets the plain map path
    at zero (``DiaLoc.start_plain``), and one without ``model.room_facts``, ``model.room_pool``
    or ``model.room_types`` gets their writers at zero (and the room reader of
    ``model.room_reader``), so the run starts as the loaded model; so does one without
    ``model.room_objects`` (with the object reader of ``model.room_object_reader``), and one
    without ``model.room_head`` gets its room gate at zero, and one without
    ``model.lidar_readers`` the lidar readers ``model.lidar_room_reader`` and
    ``model.lidar_object_reader`` name (until trained on, the lidar maps' only change); a model
    that has them takes the readers those two name, when they name one. The text
    features may come from another number of encoder layers (``model.text_layers``): the
    weights fit, and fine-tuning adapts them. Any other difference is refused. The file is read
    once. With ``model.vit_weights`` too, the ViT is those weights (``dialoc pretrain``'s
    ``vit.pt``): the checkpoint's fusion and head start on a map encoder pre-trained apart,
    which may take another map input size (``INPUT_FIELDS``; the fusion and the convolutional
    head work on any token grid). Returns whether the ViT came
    from ``model.vit_weights``.
    """
    start, saved, _ = checkpoint.load(path)
    depth = saved.model.fusion_depth
    grow = config.model.arch == 'dialoc' and depth < config.model.fusion_depth
    expected = replace(config.model, fusion_depth=depth) if grow else config.model
    expected = replace(expected, text_layers=saved.model.text_layers)
    add_plain = config.model.plain_map and not saved.model.plain_map
    if add_plain:
        expected = replace(expected, plain_map=False)
    add_rooms = config.model.room_facts and not saved.model.room_facts
    add_pool = config.model.room_pool and not saved.model.room_pool
    add_types = config.model.room_types and not saved.model.room_types
    add_objects = config.model.room_objects and not saved.model.room_objects
    add_head = config.model.room_head and not saved.model.room_head
    if add_head:
        expected = replace(expected, room_head=False)
    add_lidar = config.model.lidar_readers and not saved.model.lidar_readers
    if add_lidar:
        expected = replace(expected, lidar_readers=False)
    if add_rooms or add_pool or add_types or add_objects:
        expected = replace(expected, room_facts=not add_rooms and config.model.room_facts,
                           room_pool=not add_pool and config.model.room_pool,
                           room_types=not add_types and config.model.room_types,
                           room_objects=not add_objects and config.model.room_objects,
                           room_reader='', room_object_reader='')
    swap = config.model.arch == 'dialoc' and bool(config.model.vit_weights)
    if swap:     # the ViT comes from vit_weights, so the checkpoint's map input size is free
        expected = replace(expected, **{k: getattr(saved.model, k) for k in INPUT_FIELDS})
    checkpoint.check_architecture(path, saved.model, expected)
    state = start.state_dict()
    if swap:
        state = {k: v for k, v in state.items() if not k.startswith('vit.')}
        state.update({f'vit.{k}': v for k, v in model.map_encoder().state_dict().items()})
    if add_plain:     # the file has no A: it starts at zero
        model.start_plain()
    # What the file lacks comes from the model as built: the new paths at zero, the readers as
    # model.room_reader and model.room_object_reader loaded them. A reader the config names
    # replaces the file's too (fine-tuning on readers trained anew).
    for name, taken in (('plain', add_plain), ('room_writer', add_rooms),
                        ('room_pool', add_pool),
                        ('room_reader', add_types or bool(config.model.room_reader)),
                        ('room_type_writer', add_types),
                        ('room_object_reader',
                         add_objects or bool(config.model.room_object_reader)),
                        ('room_object_writer', add_objects), ('room_gate', add_head),
                        ('lidar_room_reader', add_lidar or bool(config.model.lidar_room_reader)),
                        ('lidar_object_reader', config.model.room_objects and (
                            add_lidar or bool(config.model.lidar_object_reader)))):
        if taken:
            state.update({f'{name}.{k}': v for k, v in getattr(model, name).state_dict().items()})
    if grow:
        model.load_shallower(state, depth)
    else:
        model.load_state_dict(state)
    if swap:
        from dialoc_ros.model.dialoc import load_vit_weights

        load_vit_weights(model.map_encoder(), Path(config.model.vit_weights))
    return swap


def extras(readout: CellReadout | None = None, writer: CellWriter | None = None,
           text_writer: TurnFactWriter | None = None) -> dict[str, Any]:
    """Return the weights a checkpoint keeps beside the model's: the read-out's, the writers'."""
    out = {}
    if readout is not None:
        out['map_readout'] = readout.state_dict()
    if writer is not None:
        out['oracle_writer'] = writer.state_dict()
    if text_writer is not None:
        out['oracle_text_writer'] = text_writer.state_dict()
    return out


def oracle_tokens(writer: CellWriter, facts: MapFactTargets):
    """Return the oracle's token additions per batch, for training and ``predict``."""
    def extra(batch: Batch) -> torch.Tensor:
        return writer(facts(batch.map_ids).to(batch.maps.device))
    return extra


def oracle_texts(writer: TurnFactWriter, vectors: TurnFactVectors):
    """Return the oracle's text additions per batch [B, T, 1, D], for training and ``predict``."""
    def extra(batch: Batch) -> torch.Tensor:
        turns = batch.texts.shape[1]
        return writer(vectors(batch.index, batch.num_turns, turns).to(batch.texts.device))
    return extra


def oracle_inputs(model: TurnByTurn, config: Config, meta: dict[str, Any], root: Path | str,
                  split: str, maps: MapStore):
    """
    Rebuild what an oracle checkpoint was handed, for scoring it on ``root``'s ``split``.

    Returns (``map_extra``, ``text_extra_for``): the map tokens' additions per batch
    (``train.oracle_map_facts``) and a maker of the text additions from the episodes scored
    (``train.oracle_turn_facts``); each is None where the checkpoint was not handed it.
    Raises :class:`~dialoc_ros.model.checkpoint.CheckpointError` for a checkpoint handed
    neither.
    """
    on_map = config.train.oracle_map_facts and 'oracle_writer' in meta
    on_turns = config.train.oracle_turn_facts and 'oracle_text_writer' in meta
    if not (on_map or on_turns):
        raise checkpoint.CheckpointError('not trained with train.oracle_map_facts '
                                         'or train.oracle_turn_facts; score it with dialoc eval')
    map_extra = None
    if on_map:
        writer = CellWriter(model.vit.embed_dim, LABEL_SIZES + FACT_SIZES)
        writer.load_state_dict(meta['oracle_writer'])
        map_extra = oracle_tokens(writer.eval(), MapFactTargets(root, maps,
                                                                cell_grid(model.vit)))
    if on_turns:
        text_writer = TurnFactWriter(config.model.text_dim)
        text_writer.load_state_dict(meta['oracle_text_writer'])
        text_writer.eval()
        facts = BenchmarkFacts(root, split)

        def text_extra_for(episodes):
            return oracle_texts(text_writer, TurnFactVectors(facts, episodes))
    else:
        text_extra_for = None
    return map_extra, text_extra_for


class EncodedMaps:
    """
    A frozen map encoder's output, computed once per map of a :class:`MapStore`.

    Used when the encoder is frozen and the maps are not augmented, so the same map always
    gives the same V: then a training step needs no encoder forward at all. The encoder runs in
    eval mode (its BatchNorm statistics stay as loaded).
    """

    def __init__(self, model: TurnByTurn):
        self.model = model
        self.features: dict[int, torch.Tensor] = {}

    def __call__(self, batch: Batch) -> torch.Tensor:
        """Return V [B, ...] for the batch's maps, encoding the ones not seen yet."""
        return self.of([int(i) for i in batch.map_ids], batch.maps)

    @torch.no_grad()
    def of(self, ids: list[int], maps: torch.Tensor) -> torch.Tensor:
        """Return V for the maps numbered ``ids`` (uint8 ``maps`` [B, 3, rows, cols])."""
        todo = sorted({i for i in ids if i not in self.features})
        if todo:
            first = {i: ids.index(i) for i in todo}
            encoder = self.model.map_encoder()
            was_training = encoder.training
            encoder.eval()
            v = self.model.encode_map(normalise(maps[[first[i] for i in todo]]))
            encoder.train(was_training)
            for i, feat in zip(todo, v):
                self.features[i] = feat
        return torch.stack([self.features[i] for i in ids])


def other_floor_loss(model: TurnByTurn, batch: Batch, logits: torch.Tensor,
                     evidence: torch.Tensor, maps: MapStore, cached: EncodedMaps | None,
                     cell_hw: tuple[int, int] | None) -> torch.Tensor:
    """
    Return the floor loss (:func:`dialoc_ros.model.losses.floor_loss`) of a batch.

    The batch's dialogs of buildings with several floors are read again on the other floor
    the dataset drew for each.
    ``logits`` and ``evidence`` are the batch's own (on the given floor); ``cell_hw`` is the
    room facts' grid for a ``model.room_facts`` model, else None.
    """
    pick = (batch.other_map_ids >= 0).nonzero().flatten()
    if pick.numel() == 0:
        return logits.sum() * 0.0
    ids = [int(batch.other_map_ids[i]) for i in pick]
    keys = [maps.key_of(i) for i in ids]
    images = torch.stack([maps.get(*key) for key in keys]).to(logits.device)
    tokens = cached.of(ids, images) if cached is not None else \
        model.encode_map(normalise(images))
    if cell_hw is not None:
        rooms = torch.stack([maps.rooms(*key, cell_hw) for key in keys]).to(logits.device)
        tokens = model.with_rooms(tokens, rooms)
    other_logits, other_evidence = model.run(tokens, batch.texts[pick], batch.text_masks[pick],
                                             with_evidence=True)
    return floor_loss(logits[pick].float(), evidence[pick].float(), other_logits.float(),
                      other_evidence.float(), batch.floor_share[pick], batch.num_turns[pick])


def train(config: Config, data_root: Path | str, out: Path | str, resume: bool = False,
          device: str = 'auto', cache_dir: Path | str | None = None, progress: bool = True
          ) -> dict[str, Any]:
    """Train ``config`` on ``data_root`` into the run folder ``out``; return the summary."""
    from tqdm import tqdm

    cfg = config.train
    out, cache_dir = Path(out), text_cache_dir(cache_dir)
    distributed = int(os.environ.get('WORLD_SIZE', '1')) > 1
    dev = pick_device(device)
    if distributed:
        dist.init_process_group('nccl' if dev.type == 'cuda' else 'gloo')
        if dev.type == 'cuda':
            dev = torch.device('cuda', int(os.environ.get('LOCAL_RANK', '0')))
            torch.cuda.set_device(dev)
    rank = dist.get_rank() if distributed else 0
    world = dist.get_world_size() if distributed else 1
    main = rank == 0
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)

    # -- data: episodes, maps, cached text features ----------------------------------------
    dataset = WayDataset(data_root)
    episodes = dataset.episodes('train')[cfg.train_skip:]
    if cfg.train_limit:
        episodes = episodes[:cfg.train_limit]
    if cfg.train_skip and not episodes:
        raise ValueError(f'train.train_skip={cfg.train_skip} leaves no training episode in '
                         f'{data_root}')
    paraphrases = {}
    if cfg.paraphrase_p > 0:
        try:
            paraphrases = {e.episode_id: e for e in dataset.episodes('train', paraphrased=True)}
        except WayFormatError:
            if main:
                print('no paraphrased/train_data.json: training without paraphrases')
    if cfg.evidence_weight and (config.model.accumulate != 'bayes' or cfg.target != 'posterior'):
        raise ValueError('train.evidence_weight needs the Bayes filter and posterior targets '
                         '(model.accumulate=bayes, train.target=posterior)')
    if cfg.floor_weight and (config.model.accumulate != 'bayes' or cfg.target != 'posterior'
                             or distributed or cfg.oracle_facts):
        raise ValueError('train.floor_weight needs the Bayes filter and posterior targets on '
                         'one process, without oracle facts (model.accumulate=bayes, '
                         'train.target=posterior, no torchrun)')
    facts = BenchmarkFacts(data_root, 'train') if cfg.target == 'posterior' else None
    if cfg.evidence_weight and facts is not None and not facts.has_alone():
        raise FactsMissing(f'{data_root}: train.evidence_weight needs the per-turn "alone" sets, '
                           'which this root was written without; write it again with this '
                           '`dialoc synth`')
    if cfg.map_aux_weight and (distributed or config.model.arch != 'dialoc'
                               or cfg.encoder_lr_scale == 0 or cfg.augment):
        raise ValueError('train.map_aux_weight needs DiaLoc on one process with its map '
                         'encoder trained and no geometric augmentation (model.arch=dialoc, '
                         'train.encoder_lr_scale > 0, train.augment=false, no torchrun)')
    if cfg.oracle_facts and (distributed or config.model.arch != 'dialoc'
                             or config.model.mode == 'single'):
        raise ValueError(f'train.{cfg.oracle_facts[0]} needs multi-turn DiaLoc on one process '
                         '(model.arch=dialoc, model.mode e or i, no torchrun)')
    if config.model.room_facts and (distributed or cfg.augment):
        raise ValueError('model.room_facts needs one process and no geometric augmentation '
                         '(train.augment=false, no torchrun): its room facts are read from '
                         'the map as it is')
    encoder = TextEncoder(config.model.text_encoder, dev, config.model.text_layers)
    cache_dir.mkdir(parents=True, exist_ok=True)
    cache_path = cache_dir / f'text_{encoder.fingerprint}.pt'
    resuming = resume and (out / 'last.pt').is_file()
    starting = cfg.init and not resuming
    # train.init gives every weight, then _init_from loads model.vit_weights itself: build
    # without reading that file first.
    model = build_model(replace(config.model, vit_weights='') if starting else config.model)
    if starting:
        swapped = _init_from(model, cfg.init, config)
        if main:
            print(f'starting from the weights of {checkpoint.resolve(cfg.init)}'
                  + (f', the ViT from {config.model.vit_weights}' if swapped else ''))
    maps = MapStore(dataset, model.input_hw).use_model(model)
    readout = map_facts = writer = train_extra = text_writer = train_text_extra = None
    if cfg.map_aux_weight or cfg.oracle_map_facts:
        map_facts = MapFactTargets(data_root, maps, cell_grid(model.vit))
    if cfg.map_aux_weight:
        readout = CellReadout(model.vit.embed_dim, LABEL_SIZES + FACT_SIZES)
    if cfg.oracle_map_facts:
        writer = CellWriter(model.vit.embed_dim, LABEL_SIZES + FACT_SIZES)
        train_extra = oracle_tokens(writer, map_facts)
    if cfg.oracle_turn_facts:
        text_writer = TurnFactWriter(config.model.text_dim)
    texts = TextCache(encoder, cache_path if main else None)
    train_data = EpisodeDataset(dataset, episodes, config, texts, maps, cfg.map_style,
                                text_form_for(config.model.mode), augment=True,
                                paraphrases=paraphrases, facts=facts)
    if text_writer is not None:
        train_text_extra = oracle_texts(text_writer, TurnFactVectors(
            facts if facts is not None else BenchmarkFacts(data_root, 'train'), episodes))
    keys = train_data.text_keys()
    if main:
        texts.fill_keys(keys, progress=progress)
    if distributed:
        dist.barrier()
        if not main:
            texts = TextCache(encoder, cache_path)
            train_data.texts = texts
    val_style = style_mix(cfg.map_style)[0]      # a mixture is selected on its first style
    select_dataset = WayDataset(cfg.select_root) if cfg.select_root else dataset
    val_maps = maps if select_dataset is dataset else \
        MapStore(select_dataset, model.input_hw).use_model(model)
    val_data = build_eval_data(select_dataset, cfg.select_split, config, encoder, val_style,
                               multi=config.model.mode != 'single', limit=cfg.val_limit,
                               cache_path=cache_path if main else None, maps=val_maps,
                               progress=progress and main) if main else None
    # The oracle's validation is handed the selection root's facts, as training is its own
    # (the training root's own targets when it selects on itself).
    val_extra = None
    if writer is not None and main:
        val_facts = map_facts if select_dataset is dataset else \
            MapFactTargets(select_dataset.root, val_maps, map_facts.grid_hw)
        val_extra = oracle_tokens(writer, val_facts)
    val_text_extra = None
    if text_writer is not None and main:
        val_text_extra = oracle_texts(text_writer, TurnFactVectors(
            BenchmarkFacts(select_dataset.root, cfg.select_split), val_data.episodes))

    sampler = torch.utils.data.DistributedSampler(train_data, shuffle=True, seed=cfg.seed) \
        if distributed else None
    generator = torch.Generator().manual_seed(cfg.seed)
    buckets = None
    if sampler is None and cfg.bucket_turns:
        buckets = TurnBuckets([min(e.num_turns, cfg.max_turns) for e in episodes],
                              cfg.batch_size, cfg.seed)
        loader = torch.utils.data.DataLoader(train_data, batch_sampler=buckets,
                                             collate_fn=collate, num_workers=cfg.workers)
    else:
        loader = torch.utils.data.DataLoader(
            train_data, batch_size=cfg.batch_size, shuffle=sampler is None, sampler=sampler,
            generator=generator if sampler is None else None, collate_fn=collate,
            num_workers=cfg.workers, drop_last=len(train_data) > cfg.batch_size * world)

    # -- model, optimiser, schedule --------------------------------------------------------
    model.to(dev)
    # before DDP sees the weights
    groups = param_groups(model, cfg.lr, cfg.encoder_lr_scale, cfg.room_head_lr_scale)
    for extra in (readout, writer, text_writer):
        if extra is not None:
            extra.to(dev)
            rate = cfg.lr * (cfg.turn_facts_lr_scale if extra is text_writer else 1.0)
            groups.append({'params': list(extra.parameters()), 'lr': rate})
    params = [p for group in groups for p in group['params']]
    net = torch.nn.parallel.DistributedDataParallel(model) if distributed else model
    opt_cls = torch.optim.AdamW if cfg.optimizer == 'adamw' else torch.optim.Adam
    optimizer = opt_cls(groups, lr=cfg.lr, weight_decay=cfg.weight_decay)
    total_steps = cfg.epochs * max(1, len(loader))
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer,
                                                  warmup_cosine(cfg.warmup_steps, total_steps))
    start_epoch, best, step = 0, -math.inf, 0
    if resuming:
        state = checkpoint.load_resume(out / 'last.pt', config.model)
        model.load_state_dict(state['model'])
        for extra, key, knob in ((readout, 'map_readout', 'train.map_aux_weight'),
                                 (writer, 'oracle_writer', 'train.oracle_map_facts'),
                                 (text_writer, 'oracle_text_writer', 'train.oracle_turn_facts')):
            if extra is not None:
                if key not in state:
                    raise ValueError(f'{out / "last.pt"}: written without {knob}; resume it '
                                     'with the settings it was started with')
                extra.load_state_dict(state[key])
        optimizer.load_state_dict(state['optimizer'])
        scheduler.load_state_dict(state['scheduler'])
        start_epoch, best, step = state['epoch'] + 1, state['best'], state['step']
        if main:
            print(f'resuming {out} after epoch {state["epoch"] + 1}')
    if main:
        out.mkdir(parents=True, exist_ok=True)
        (out / 'config.json').write_text(json.dumps(config.to_dict(), indent=1) + '\n')
    autocast = bf16_autocast(cfg.bf16, dev)
    # DistributedDataParallel syncs gradients in its own forward, so it keeps the plain path.
    cached = EncodedMaps(model) if (cfg.encoder_lr_scale == 0.0 and not cfg.augment
                                    and not distributed) else None

    # -- epochs ----------------------------------------------------------------------------
    started = time.perf_counter()
    for epoch in range(start_epoch, cfg.epochs):
        epoch_started = time.perf_counter()
        net.train()
        train_data.set_epoch(epoch)
        for order in (sampler, buckets):
            if order is not None:
                order.set_epoch(epoch)
        sums: dict[str, float] = {}
        bar = tqdm(loader, desc=f'epoch {epoch + 1}/{cfg.epochs}', unit='batch',
                   disable=not (progress and main))
        for batch in bar:
            batch = batch.to(dev)
            with autocast:
                if distributed:                   # DDP syncs gradients in its own forward
                    logits, evidence = net(normalise(batch.maps), batch.texts,
                                           batch.text_masks, with_evidence=True)
                else:
                    tokens = cached(batch) if cached is not None else \
                        model.encode_map(normalise(batch.maps))
                    if readout is not None:       # the encoder's own tokens feed the read-out
                        cell_logits = readout(tokens, model.vit.patch_embed.grid_size)
                    tokens = model.with_rooms(tokens, batch.rooms)
                    tokens, texts = handed(tokens, batch, train_extra, train_text_extra)
                    logits, evidence = model.run(tokens, texts, batch.text_masks,
                                                 with_evidence=True)
            truth_weight = cfg.target_truth_weight if facts is not None else 1.0
            targets = belief_target(batch.center_uv, batch.sigma_uv, logits.shape[-2:],
                                    batch.consistent_uv, batch.consistent_mask, truth_weight)
            evidence_targets = belief_target(
                batch.center_uv, batch.sigma_uv, logits.shape[-2:], batch.alone_uv,
                batch.alone_mask, truth_weight) if cfg.evidence_weight else None
            loss, parts = dialoc_loss(logits.float(), targets, batch.num_turns, cfg.alpha,
                                      cfg.beta, None if evidence is None else evidence.float(),
                                      evidence_targets, cfg.evidence_weight)
            if cfg.floor_weight:
                with autocast:
                    lf = other_floor_loss(model, batch, logits, evidence, maps, cached,
                                          config.model.cell_hw if config.model.room_facts
                                          else None)
                loss = loss + cfg.floor_weight * lf
                parts['floor'], parts['loss'] = float(lf.detach()), float(loss.detach())
            if readout is not None:
                aux = map_fact_loss(cell_logits, map_facts(batch.map_ids).to(dev))
                loss = loss + cfg.map_aux_weight * aux
                parts['map_aux'], parts['loss'] = float(aux.detach()), float(loss.detach())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            optimizer.step()
            scheduler.step()
            step += 1
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + v
            bar.set_postfix(loss=f'{parts["loss"]:.3f}')
        record: dict[str, Any] = {
            'epoch': epoch + 1, 'step': step, 'lr': scheduler.get_last_lr()[0],
            **{f'train_{k}': round(v / max(1, len(loader)), 5) for k, v in sums.items()},
            'epoch_seconds': round(time.perf_counter() - epoch_started, 1)}
        if main and ((epoch + 1) % cfg.eval_every == 0 or epoch + 1 == cfg.epochs):
            beliefs = predict(model, val_data, dev, cfg.batch_size, progress=False,
                              decode=cfg.select_decode, map_extra=val_extra,
                              text_extra=val_text_extra)
            metrics = score_beliefs(select_dataset, beliefs,
                                    per_turn=val_data.text_form != 'dialog')
            record['val'] = {'split': cfg.select_split, 'root': str(select_dataset.root),
                             'decode': cfg.select_decode, 'episodes': len(beliefs),
                             **metrics['final']}
            score = _selection_score(metrics, cfg.select_metric)
            if score > best:
                best = score
                checkpoint.save(out / 'best.pt', model, config, epoch=epoch + 1,
                                metrics=record['val'],
                                **extras(writer=writer, text_writer=text_writer))
                record['best'] = True
        if main:
            with (out / 'log.jsonl').open('a', encoding='utf-8') as f:
                f.write(json.dumps(record) + '\n')
            val = record.get('val')
            print(f'epoch {epoch + 1}: loss {record.get("train_loss", 0):.4f}'
                  + (f', {cfg.select_split} LE {val["le_m"]:.2f} m, Acc@5 '
                     f'{val["acc_pct"]["5"]:.1f}%' if val else '')
                  + (' (best)' if record.get('best') else '')
                  + f', {record["epoch_seconds"]:.0f} s')
            checkpoint.save_resume(out / 'last.pt', model, config, optimizer, scheduler,
                                   epoch, best, step, **extras(readout, writer, text_writer))
        if distributed:
            dist.barrier()
    summary = {'epochs': cfg.epochs, 'steps': step, 'world_size': world,
               'seconds': round(time.perf_counter() - started, 1), 'best_score': best,
               'select_metric': cfg.select_metric, 'device': str(dev)}
    if main:
        (out / 'train_summary.json').write_text(json.dumps(summary, indent=1) + '\n')
    if distributed:
        dist.destroy_process_group()
    return summary
