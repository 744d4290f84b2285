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
Configuration of models and training: one dataclass each, and the named presets.

Every knob is a named field with its default visible here; presets override a few of them and
the command line overrides any (``dialoc train --preset tiny-cpu --set train.epochs=3``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
import math
from typing import Any

from dialoc_ros.data.scoring import DECODERS
from dialoc_ros.data.way import MAP_STYLES, style_mix

ARCHITECTURES = ('dialoc', 'lingunet')
MODES = ('e', 'i', 'single')
ACCUMULATIONS = ('state', 'bayes')
TARGETS = ('gaussian', 'posterior')
VIT_STEMS = ('patch', 'conv', 'resnet')
# The DiaLoc map input's size: a ViT's weights fit any of them (its position embeddings are
# resampled), and so do the fusion and the convolutional head.
INPUT_FIELDS = ('map_size', 'map_width', 'map_detail', 'heatmap_size')


@dataclass(frozen=True)
class ModelConfig:
    """The architecture: what a checkpoint must match to be loaded."""

    arch: str = 'dialoc'                 # 'dialoc' or 'lingunet'
    mode: str = 'e'                      # 'e' explicit, 'i' implicit, 'single' (one shot)
    # Map encoder (DiaLoc): a timm ViT; depth/width override the named variant.
    vit: str = 'vit_tiny_patch16_224'
    vit_depth: int = 0                   # 0 keeps the variant's depth
    vit_stem: str = 'patch'              # 'patch' (16 x 16 linear), 'conv' or 'resnet' (hybrid)
    vit_weights: str = ''                # a local .pth/.safetensors/.npz file, or '' (scratch)
    vit_drop_path: float = 0.0           # stochastic depth in the ViT blocks (training only)
    map_size: int = 224                  # DiaLoc input rows (anisotropic resize)
    map_width: int = 0                   # DiaLoc input columns; 0 = square (map_size)
    # 2: the conv stem reads the map at twice map_size x map_width through a fine-detail
    # branch beside it (the same token grid, so the same cost per turn); 1: no branch.
    map_detail: int = 1
    # Text encoder: frozen, a transformers folder; '' = all-MiniLM-L6-v2 from its package.
    text_encoder: str = ''
    text_dim: int = 384                  # hidden size of the text encoder
    text_layers: int = 0                 # use the encoder's first N layers; 0 = all of them
    max_turn_tokens: int = 100           # N, tokens of one turn
    max_dialog_tokens: int = 256         # single-shot: tokens of the whole dialog
    # Fusion encoder Phi.
    fusion_depth: int = 1
    fusion_heads: int = 3
    fusion_mlp_ratio: float = 2.0
    dropout: float = 0.0
    # DiaLoc-e: also hand the fusion V itself every turn, x_t = V * S_{t-1} + A V, with A a
    # linear layer that starts at zero (a checkpoint without it loads and computes the same).
    plain_map: bool = False
    # DiaLoc-e with the Bayes filter: false reads V alone every turn (x_t = V, as the first turn
    # always does), so a turn's evidence depends on the map and its own words only and the
    # filter's sum does all the accumulating.
    state_input: bool = True
    # DiaLoc: read the rooms from the map itself (dialoc_ros.data.rooms, a morphological room
    # segmentation at the map's own resolution) and write three facts per heatmap cell into the
    # map tokens through a linear layer that starts at zero: whether its room has a window, the
    # room's doors, and corner, between or middle (map_labels.RoomWriter).
    room_facts: bool = False
    # With room_facts: every token is also handed the mean of its room's tokens, through a linear
    # layer that starts at zero (map_labels.RoomPool), so what is seen anywhere in a room reaches
    # all of it.
    room_pool: bool = False
    # With room_facts: the room reader (room_reader.py, a CNN on each room's crop of the map at
    # its own resolution, trained apart and frozen) names every room's type, written into its
    # cells through a linear layer that starts at zero. room_reader: the reader's weights file
    # (dialoc room-reader's reader.pt, or a checkpoint, 'default' too, whose reader is taken),
    # read when the model is built; a checkpoint holds them.
    room_types: bool = False
    room_reader: str = ''
    # With room_types: the object reader (the same CNN trained to tell the furniture kinds in a
    # room, frozen) writes one yes or no per kind into every cell of the room, through a linear
    # layer that starts at zero. room_object_reader: its weights file (dialoc room-reader
    # --target objects, or a checkpoint's object reader), read when the model is built.
    room_objects: bool = False
    room_object_reader: str = ''
    # With room_types: a second room reader (and object reader, with room_objects) for the maps
    # rooms.is_lidar_map calls lidar maps (a robot's SLAM map: walls and boxes seen as thin
    # lines), trained on lidar-SLAM rooms; every other map is read by the first pair.
    # lidar_room_reader, lidar_object_reader: their weights files (as room_reader's), read when
    # the model is built; a checkpoint holds them.
    lidar_readers: bool = False
    lidar_room_reader: str = ''
    lidar_object_reader: str = ''
    # With room_types and accumulate='bayes': the head's room-aligned term (dialoc.RoomGate).
    # Each heatmap cell's evidence gains the product of the head's last features there with an
    # embedding, zero at the start, of that cell's room: its type as the reader names it, its
    # furniture (with room_objects) and whether it is inside a room. The tokens are 4 x 4
    # cells wide, so without it a turn's evidence is blurred across small rooms.
    room_head: bool = False
    # How turns add up. 'state': the heatmap is read from S_t alone (the paper). 'bayes': the
    # head reads each S_t as that turn's evidence, and the belief is a Bayes filter over turns
    # in log space, B_t = motion_t(B_{t-1}) + E_t, whose motion step (a learnt, text-gated
    # max-pool dilation and decay of B_{t-1}) lets a walk spread the old belief. The state
    # update S_t = Phi(V * S_{t-1}, L_t) is DiaLoc-e's either way.
    accumulate: str = 'state'
    motion_kernel: int = 9               # 'bayes': dilation window, heatmap cells (odd)
    # 'bayes': the robust update. Each turn's evidence, normalised to peak 1, is mixed with a
    # floor, E_t -> log(eps + (1 - eps) exp(E_t - max E_t)), so one wrong answer cannot rule a
    # cell out for good. No weights: set it at inference (dialoc eval --evidence-floor); 0 is
    # the plain sum.
    evidence_floor: float = 0.0
    # The fact filter (dialoc_ros.model.fact_filter): its log evidence, this many times, is
    # added to the belief after each turn; it needs the turn reader the checkpoint carries
    # (scripts/add_fact_filter.py) and the rooms read from the map (model.room_types). No
    # weights of the model: 0 is the model alone (dialoc eval --fact-weight 0).
    fact_weight: float = 0.0
    # With the floor unknown, the filter also weighs the floors: each floor's share times what
    # its weighted evidence is worth under that floor's belief (the joint posterior over floor
    # and cell); false keeps the floors' shares the model's own.
    fact_floors: bool = False
    # Head: the G x G' token grid (14 x 14 at 224) to a 4G x 4G' map of logits; heatmap_size
    # is its rows (56 at 224).
    heatmap_size: int = 56
    head_channels: int = 64
    # LingUNet baselines.
    lingunet_map_hw: tuple[int, int] = (455, 780)   # (rows, cols) of the map input
    lingunet_channels: int = 64
    lingunet_lstm: int = 300             # BiLSTM hidden size per direction

    @property
    def input_hw(self) -> tuple[int, int]:
        """(rows, cols) of the map this architecture takes."""
        if self.arch == 'lingunet':
            return tuple(self.lingunet_map_hw)  # type: ignore[return-value]
        rows, cols = self.token_hw
        return self.map_detail * rows, self.map_detail * cols

    @property
    def cell_hw(self) -> tuple[int, int]:
        """(rows, cols) of a DiaLoc heatmap: 4 x 4 cells per ViT token."""
        rows, cols = self.token_hw
        return rows // 4, cols // 4

    @property
    def room_channels(self) -> int:
        """Channels of the room input (``room_reader.room_input``) this model takes."""
        from dialoc_ros.data.synth.buildings import KINDS

        return 4 + int(self.room_types) + (len(KINDS) if self.room_objects else 0)

    @property
    def token_hw(self) -> tuple[int, int]:
        """(rows, cols) of the map a DiaLoc ViT's 16 x 16 patches tile: its token grid x 16."""
        return self.map_size, self.map_width or self.map_size

    def __post_init__(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise ValueError(f'model.arch {self.arch!r}: expected one of {ARCHITECTURES}')
        if self.mode not in MODES:
            raise ValueError(f'model.mode {self.mode!r}: expected one of {MODES}')
        if self.accumulate not in ACCUMULATIONS:
            raise ValueError(f'model.accumulate {self.accumulate!r}: expected one of '
                             f'{ACCUMULATIONS}')
        if self.accumulate == 'bayes' and (self.arch != 'dialoc' or self.mode == 'single'):
            raise ValueError("model.accumulate='bayes' needs model.arch=dialoc and a "
                             "multi-shot model.mode ('e' or 'i')")
        if self.plain_map and (self.arch != 'dialoc' or self.mode != 'e'):
            raise ValueError('model.plain_map=true needs model.arch=dialoc and model.mode=e '
                             f'(got {self.arch}, {self.mode})')
        if not self.state_input and (self.arch != 'dialoc' or self.mode != 'e'
                                     or self.accumulate != 'bayes' or self.plain_map):
            raise ValueError('model.state_input=false needs model.arch=dialoc, model.mode=e, '
                             "model.accumulate='bayes' and no model.plain_map (got "
                             f'{self.arch}, {self.mode}, {self.accumulate}, '
                             f'plain_map={self.plain_map})')
        if (self.room_pool or self.room_types) and not self.room_facts:
            raise ValueError(f'model.{"room_pool" if self.room_pool else "room_types"}=true '
                             'needs model.room_facts=true')
        if self.room_reader and not self.room_types:
            raise ValueError('model.room_reader needs model.room_types=true')
        if self.room_objects and not self.room_types:
            raise ValueError('model.room_objects=true needs model.room_types=true')
        if self.room_head and (not self.room_types or self.accumulate != 'bayes'):
            raise ValueError('model.room_head=true needs model.room_types=true and '
                             "model.accumulate='bayes'")
        if self.room_object_reader and not self.room_objects:
            raise ValueError('model.room_object_reader needs model.room_objects=true')
        if self.lidar_readers and not self.room_types:
            raise ValueError('model.lidar_readers=true needs model.room_types=true')
        if (self.lidar_room_reader or self.lidar_object_reader) and not self.lidar_readers:
            raise ValueError('model.lidar_room_reader and model.lidar_object_reader need '
                             'model.lidar_readers=true')
        if self.lidar_object_reader and not self.room_objects:
            raise ValueError('model.lidar_object_reader needs model.room_objects=true')
        if self.room_facts and self.arch != 'dialoc':
            raise ValueError(f'model.room_facts=true needs model.arch=dialoc, got {self.arch}')
        if not (self.fact_weight >= 0.0 and math.isfinite(self.fact_weight)):
            raise ValueError(f'model.fact_weight must be 0 or more, got {self.fact_weight}')
        if self.fact_weight and not self.room_types:
            raise ValueError('model.fact_weight needs model.room_types=true (the rooms it '
                             'weighs are read from the map)')
        if not 0.0 <= self.evidence_floor < 1.0:
            raise ValueError(f'model.evidence_floor must be in [0, 1), got {self.evidence_floor}')
        if self.evidence_floor and self.accumulate != 'bayes':
            raise ValueError("model.evidence_floor needs model.accumulate='bayes'")
        if self.motion_kernel < 1 or self.motion_kernel % 2 == 0:
            raise ValueError(f'model.motion_kernel must be odd and positive, '
                             f'got {self.motion_kernel}')
        if self.vit_stem not in VIT_STEMS:
            raise ValueError(f'model.vit_stem {self.vit_stem!r}: expected one of {VIT_STEMS}')
        if not 0.0 <= self.vit_drop_path < 1.0:
            raise ValueError(f'model.vit_drop_path must be in [0, 1), got {self.vit_drop_path}')
        if self.map_size % 16:
            raise ValueError(f'model.map_size must be a multiple of 16, got {self.map_size}')
        if self.map_width % 16 or self.map_width < 0:
            raise ValueError('model.map_width must be 0 (square) or a multiple of 16, '
                             f'got {self.map_width}')
        if self.map_detail not in (1, 2):
            raise ValueError(f'model.map_detail must be 1 or 2, got {self.map_detail}')
        if self.map_detail == 2 and self.vit_stem != 'conv':
            raise ValueError("model.map_detail=2 needs model.vit_stem='conv', "
                             f'got {self.vit_stem!r}')
        if self.heatmap_size != 4 * (self.map_size // 16):
            raise ValueError('model.heatmap_size must be 4x the patch grid '
                             f'({4 * (self.map_size // 16)}), got {self.heatmap_size}')
        if self.text_layers < 0:
            raise ValueError(f'model.text_layers must be 0 (all) or a layer count, '
                             f'got {self.text_layers}')


@dataclass(frozen=True)
class TrainConfig:
    """The training run: optimisation, losses, data, augmentation, selection."""

    epochs: int = 30
    batch_size: int = 16
    lr: float = 2e-5
    # The map encoder's lr, as a share of lr. At 0 the encoder is frozen: it gets no
    # gradients (so it costs no backward pass and takes no part in grad_clip's norm) and its
    # weights stay as loaded; the BatchNorm statistics of a conv or ResNet stem still follow
    # the training maps.
    encoder_lr_scale: float = 1.0
    weight_decay: float = 0.01
    optimizer: str = 'adamw'             # 'adamw' or 'adam'
    warmup_steps: int = 0
    grad_clip: float = 1.0
    sigma_m: float = 3.0                 # Gaussian target, metres
    # What the heatmap after each turn is trained towards. 'gaussian': a Gaussian at the true
    # spot (the paper). 'posterior': the benchmark's consistent set after that turn (the
    # waypoints where everything said so far holds, from facts/), each a Gaussian of sigma_m,
    # mixed with the true spot's Gaussian by target_truth_weight. Needs a synthetic root.
    target: str = 'gaussian'
    target_truth_weight: float = 0.25
    alpha: float = 0.0                   # multi-shot decay
    # Weight of the evidence loss (Bayes filter only): each turn's own evidence E_t, read as a
    # heatmap, trained towards the waypoints where that turn's facts alone hold (facts/ 'alone'
    # sets, mixed with the true spot by target_truth_weight), so that adding the turns' log
    # evidence intersects what they say. 0 = off. Needs a synthetic root written with 'alone'.
    evidence_weight: float = 0.0
    # Weight of the floor loss (Bayes filter only): in a building of several floors, the
    # dialog is also read on one other floor's map, and each turn's log mass of the two floors
    # (the summed log Z of :mod:`dialoc_ros.data.floors`) is trained towards the share of the
    # consistent waypoints that lie on each, so that the floor-unknown belief (--floors all)
    # can weigh the floors by it. 0 = off. Needs a synthetic root (its facts).
    floor_weight: float = 0.0
    # Weight of an auxiliary loss on the map encoder's tokens: a linear read-out of each token's
    # cells learns what the generator drew there (room type, furniture, colour) and what a
    # dialog can say of it (the room's window and doors, corner or middle); see map_labels.py.
    # 0 = off. Needs a synthetic root, DiaLoc, a trained encoder and no geometric augmentation.
    map_aux_weight: float = 0.0
    # A diagnostic, never a localizer: the same six per-cell labels are handed to the fusion,
    # written into the map tokens by a linear layer that starts at zero (map_labels.CellWriter),
    # in training and in its validation. It measures what a perfect reading of the map would
    # give; every command that localizes refuses such a checkpoint (checkpoint.load), and
    # scripts/oracle_map_facts.py scores it. Needs a synthetic root, DiaLoc and one process.
    oracle_map_facts: bool = False
    # The same diagnostic on the words' side: each turn's facts, as the generator planned them,
    # are written into every text token of that turn (turn_facts.TurnFactWriter, zero at the
    # start), in training and in its validation; refused and scored as oracle_map_facts is.
    oracle_turn_facts: bool = False
    # The turn-fact writer's learning rate as a multiple of train.lr: its rows for a slot learn
    # only on the turns that say it, so at the model's rate it hardly opens in an epoch.
    turn_facts_lr_scale: float = 1.0
    # With model.room_head: the room gate's learning rate is lr times this (its embedding
    # starts at zero, and at lr alone it hardly moves in an epoch of fine-tuning).
    room_head_lr_scale: float = 1.0
    beta: float = 1.0                    # auxiliary loss weight
    map_style: str = 'floorplan'         # a map style, 'mixed' or 'mixed:floorplan,slam,...'
    paraphrase_p: float = 0.0            # chance to train on the paraphrased dialog
    max_turns: int = 6                   # longer dialogs keep their last turns
    augment: bool = True                 # colour jitter, resized crop, 180-degree rotation
    # Batches of dialogs of the same length (shuffled within chunks of 64 batches), so that
    # short dialogs are not padded to the longest of a random batch.
    bucket_turns: bool = True
    crop_scale: tuple[float, float] = (0.75, 1.0)
    crop_ratio: tuple[float, float] = (0.9, 1.0)
    select_metric: str = 'acc5'          # best checkpoint on valUnseen: acc5, acc0 or le
    select_split: str = 'valUnseen'
    # Where that split is read: '' is the training root; another benchmark root keeps the
    # selection seed apart from the training seed.
    select_root: str = ''
    select_decode: str = 'argmax'        # the decode rule the selection scores (scoring.DECODERS)
    eval_every: int = 1                  # epochs between validations
    val_limit: int = 0                   # episodes per validation (0 = all)
    train_limit: int = 0                 # episodes of train used (0 = all)
    # Episodes of train skipped before train_limit counts (a later fine-tuning stage takes
    # the dialogs an earlier one left out).
    train_skip: int = 0
    bf16: bool = False                   # bf16 autocast on the CPU (fp32 in tests)
    seed: int = 0
    workers: int = 0                     # DataLoader workers
    threads: int = 0                     # torch threads (0 = torch's default)
    # A checkpoint whose weights the run starts from ('default': the bundled one), of the
    # same architecture; the optimiser and schedule start afresh (fine-tuning). '' = none.
    init: str = ''

    @property
    def oracle_facts(self) -> tuple[str, ...]:
        """Return the oracle diagnostics set (``oracle_map_facts``, ``oracle_turn_facts``)."""
        return tuple(k for k in ('oracle_map_facts', 'oracle_turn_facts') if getattr(self, k))

    def __post_init__(self) -> None:
        try:                              # mixed[:a,b]: a style drawn per sample
            style_mix(self.map_style)
        except ValueError:
            raise ValueError(f'train.map_style {self.map_style!r}: expected one of '
                             f'{", ".join(MAP_STYLES)}, mixed or mixed:STYLE,STYLE') from None
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f'train.alpha must be in [0, 1], got {self.alpha}')
        if self.select_decode not in DECODERS:
            raise ValueError(f'train.select_decode {self.select_decode!r}: '
                             f'{", ".join(DECODERS)}')
        if self.target not in TARGETS:
            raise ValueError(f'train.target {self.target!r}: expected one of {TARGETS}')
        if self.evidence_weight < 0:
            raise ValueError(f'train.evidence_weight must be at least 0, '
                             f'got {self.evidence_weight}')
        if self.floor_weight < 0:
            raise ValueError(f'train.floor_weight must be at least 0, got {self.floor_weight}')
        if self.map_aux_weight < 0:
            raise ValueError(f'train.map_aux_weight must be at least 0, '
                             f'got {self.map_aux_weight}')
        if self.room_head_lr_scale <= 0:
            raise ValueError('train.room_head_lr_scale must be above 0, '
                             f'got {self.room_head_lr_scale}')
        if self.turn_facts_lr_scale <= 0:
            raise ValueError('train.turn_facts_lr_scale must be above 0, '
                             f'got {self.turn_facts_lr_scale}')
        if not 0.0 <= self.target_truth_weight <= 1.0:
            raise ValueError('train.target_truth_weight must be in [0, 1], '
                             f'got {self.target_truth_weight}')
        if self.select_metric not in ('acc5', 'acc0', 'le'):
            raise ValueError(f'train.select_metric {self.select_metric!r}: acc5, acc0 or le')
        if not 0.0 <= self.encoder_lr_scale <= 1.0:
            raise ValueError('train.encoder_lr_scale must be in [0, 1], '
                             f'got {self.encoder_lr_scale}')
        if self.optimizer not in ('adamw', 'adam'):
            raise ValueError(f'train.optimizer {self.optimizer!r}: adamw or adam')
        if self.train_limit < 0 or self.train_skip < 0:
            raise ValueError('train.train_limit and train.train_skip must be at least 0, '
                             f'got {self.train_limit} and {self.train_skip}')
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError('train.epochs and train.batch_size must be at least 1')


@dataclass(frozen=True)
class PretrainConfig:
    """Map-only pre-training of the ViT (``dialoc pretrain``): the buildings and the schedule."""

    buildings: int = 1500
    held_out: int = 60                   # buildings kept out of training, for the accuracies
    epochs: int = 8
    batch_size: int = 32
    lr: float = 5e-4
    weight_decay: float = 0.05
    warmup_steps: int = 100
    two_floor_share: float = 0.4
    seed: int = 1000
    bf16: bool = False                   # `dialoc pretrain` takes the preset's train.bf16
    threads: int = 0
    facts: bool = False                  # also the room facts: window, doors, corner/middle
    init: str = ''                       # a checkpoint whose ViT to start from ('' = random)
    # model.map_detail > 1: the stem's weights on the detail channels start at random, with
    # this share of the spread of its colour channels' weights (0: at zero, as the model does)
    detail_open: float = 0.0

    def __post_init__(self) -> None:
        if self.buildings < 2 or not 1 <= self.held_out < self.buildings:
            raise ValueError('pretrain: need at least 2 buildings and 1 <= held_out < '
                             f'buildings, got buildings={self.buildings}, '
                             f'held_out={self.held_out}')
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError('pretrain: epochs and batch_size must be at least 1')
        if not 0.0 <= self.detail_open <= 1.0:
            raise ValueError(f'pretrain: detail_open must be in [0, 1], got {self.detail_open}')


@dataclass(frozen=True)
class Config:
    """A whole run: the model and its training."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON and checkpoints."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> 'Config':
        """Rebuild from :meth:`to_dict` output; unknown keys are an error."""
        return cls(model=_build(ModelConfig, data.get('model', {}), 'model'),
                   train=_build(TrainConfig, data.get('train', {}), 'train'))


def _build(cls, data: dict[str, Any], where: str):
    names = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f'{where}: unknown settings {", ".join(unknown)}')
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return cls(**values)


def override(config: Config, assignments: list[str]) -> Config:
    """
    Apply ``section.name=value`` strings (``train.epochs=3``, ``model.mode=i``).

    Each section is checked once, with all of its assignments made, so settings that must change
    together can (``model.map_size=288`` with ``model.heatmap_size=72``); a later assignment of
    the same name wins.
    """
    changes: dict[str, dict[str, Any]] = {'model': {}, 'train': {}}
    for text in assignments:
        key, sep, raw = text.partition('=')
        section, _, name = key.strip().partition('.')
        if not sep or section not in ('model', 'train') or not name:
            raise ValueError(f'override {text!r}: expected section.name=value, e.g. '
                             'train.epochs=3 or model.fusion_depth=3')
        part = getattr(config, section)
        known = {f.name: f for f in fields(part)}
        if name not in known:
            raise ValueError(f'override {text!r}: {section} has no setting {name!r} '
                             f'(known: {", ".join(sorted(known))})')
        current = getattr(part, name)
        try:
            value = _parse(raw.strip(), current)
        except ValueError:
            raise ValueError(f'override {text!r}: cannot read {raw!r} as '
                             f'{type(current).__name__}') from None
        changes[section][name] = value
    for section, values in changes.items():
        if values:
            config = replace(config, **{section: replace(getattr(config, section), **values)})
    return config


def parse_flag(raw: str) -> bool:
    """Read a yes/no value: 1, true, yes, on or 0, false, no, off (any case)."""
    if raw.lower() in ('1', 'true', 'yes', 'on'):
        return True
    if raw.lower() in ('0', 'false', 'no', 'off'):
        return False
    raise ValueError(f'expected true or false, got {raw!r}')


def _parse(raw: str, current: Any) -> Any:
    if isinstance(current, bool):
        return parse_flag(raw)
    if isinstance(current, tuple):
        parts = [p for p in raw.strip('()[] ').split(',') if p.strip()]
        kind = type(current[0]) if current else float
        return tuple(kind(p) for p in parts)
    return type(current)(raw)


PRESETS: dict[str, Config] = {
    # Trains to a useful model in about 40 minutes on a 2-core CPU with native bf16 (on an
    # AVX2-only CPU it trains in fp32, two to three times as long): a 6-layer ViT-tiny from
    # scratch behind a convolutional stem (with the plain patch projection the same budget
    # learnt the hallway but hardly any room type), MiniLM text, one fusion block, both map
    # styles mixed. The target is sharper than the paper's (1 m, Graph_LED's value): the
    # synthetic rooms are 3-6 m wide and a 3 m Gaussian spans several of them, which left too
    # little signal for this budget. Every turn is supervised (alpha = 1) for the same reason.
    'tiny-cpu': Config(
        model=ModelConfig(vit='vit_tiny_patch16_224', vit_depth=6, vit_stem='conv',
                          fusion_depth=1, fusion_heads=3, head_channels=48,
                          lingunet_map_hw=(228, 390), lingunet_channels=48,
                          lingunet_lstm=128),
        train=TrainConfig(epochs=10, batch_size=16, lr=5e-4, weight_decay=0.05,
                          warmup_steps=100, sigma_m=1.0, alpha=1.0, beta=1.0,
                          map_style='mixed', paraphrase_p=0.3, bf16=True, val_limit=300)),
    # The recipe of issue 18's quality work, for 2 CPU cores: tiny-cpu's architecture with
    # the map-pre-trained ViT frozen (model.vit_weights) and its output cached per map (no map
    # augmentation: many generated buildings instead), turns bucketed by dialog length, the
    # per-turn evidence added up in log space (accumulate='bayes'), each turn trained towards
    # the benchmark's consistent set (target='posterior'), no auxiliary loss (the posterior
    # already keeps early beliefs spread), epochs selected by Acc@5 under the acc5 decode.
    'tiny-cpu-bayes': Config(
        model=ModelConfig(vit='vit_tiny_patch16_224', vit_depth=6, vit_stem='conv',
                          fusion_depth=1, fusion_heads=3, head_channels=48,
                          accumulate='bayes', lingunet_map_hw=(228, 390),
                          lingunet_channels=48, lingunet_lstm=128),
        train=TrainConfig(epochs=3, batch_size=16, lr=5e-4, encoder_lr_scale=0.0,
                          weight_decay=0.05, warmup_steps=200, sigma_m=1.0, alpha=1.0,
                          beta=0.0, target='posterior', target_truth_weight=0.25,
                          map_style='mixed', paraphrase_p=0.3, augment=False,
                          bucket_turns=True, select_decode='acc5', val_limit=300)),
    # The paper's setting: ViT-B/16 (ImageNet-21k weights from a local file), BERT-base from
    # a local folder, depth 3, batch 16, 30 epochs, AdamW 2e-5, the paper's augmentations.
    'paper': Config(
        model=ModelConfig(vit='vit_base_patch16_224', fusion_depth=3, fusion_heads=12,
                          text_encoder='bert-base-uncased', text_dim=768, head_channels=256,
                          fusion_mlp_ratio=4.0, dropout=0.1),
        train=TrainConfig(epochs=30, batch_size=16, lr=2e-5, alpha=0.0, beta=1.0)),
    # For tests: tiny everywhere, fp32, no augmentation.
    'test': Config(
        model=ModelConfig(vit='vit_tiny_patch16_224', vit_depth=1, map_size=64,
                          heatmap_size=16, fusion_depth=1, fusion_heads=2, head_channels=8,
                          lingunet_map_hw=(64, 96), lingunet_channels=8, lingunet_lstm=16),
        train=TrainConfig(epochs=1, batch_size=4, lr=1e-3, augment=False, val_limit=8)),
}


def preset(name: str) -> Config:
    """Look up a named preset: tiny-cpu, paper or test."""
    if name not in PRESETS:
        raise ValueError(f'preset {name!r}: expected one of {", ".join(sorted(PRESETS))}')
    return PRESETS[name]
