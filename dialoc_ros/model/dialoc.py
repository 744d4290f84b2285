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
DiaLoc: a ViT map encoder, a fusion encoder Phi over the dialog turns, a conv/deconv head.

V = ViT(map) is M x C patch tokens (class token dropped), computed once per map. Each turn's
text tokens L_t come from the frozen text encoder, projected to C. A fusion block is
self-attention over the M state tokens, cross-attention with the state as queries and the turn's
tokens as keys and values (padding masked), and a feed-forward layer; Phi is ``fusion_depth`` of
them followed by a LayerNorm (which keeps S at unit scale across turns). The state update is

- DiaLoc-e (explicit): S_0 = 1, S_t = Phi(V * S_{t-1}, L_t)
- DiaLoc-i (implicit): S_0 = V, S_t = Phi(S_{t-1}, L_t)
- single-shot: one step with the whole dialog as L.

With ``plain_map`` DiaLoc-e reads V itself beside V * S_{t-1}: S_t = Phi(V * S_{t-1} + A V,
L_t), A linear and zero at the start. The state then rescales the map's features only in the
first term, and a later turn's words can still meet the map as the first turn's did. With
``state_input`` false (Bayes only) every turn reads V alone, x_t = V: E_t depends on the map and
the turn's own words, and the filter below does all the accumulating.

With ``accumulate='bayes'`` the head reads each S_t as the evidence E_t of turn t, and the
heatmap is a Bayes filter over turns in log space: B_0 = 0, B_t = motion_t(B_{t-1}) + E_t. The
motion step is gated by the turn's text: a decay keep_t in (0, 1) of the old belief (facts of a
room left behind stop holding) and a share spread_t of it replaced by its max-pool dilation (the
observer walked somewhere near). Intersecting what each turn allows is then the default, not
something the state has to learn. The state is the pair (S_t, B_t). With ``evidence_floor``
eps > 0 the update is robust: E_t, normalised to peak 1, is mixed with the floor eps in
likelihood space (:func:`floor_evidence`), so one wrong answer cannot rule the truth out.

The head reads S as a 14 x 14 x C map and upsamples it to a 56 x 56 heatmap of logits (at the
paper's square 224 input; ``map_width`` keeps more of a wide map's columns).
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

from dialoc_ros.model.base import resnet_stages, TurnByTurn
from dialoc_ros.model.config import Config, ModelConfig
from dialoc_ros.model.map_labels import CellWriter, ROOM_CLASSES, RoomPool, RoomWriter
import torch
from torch import nn
import torch.nn.functional as F


def build_vit(config: ModelConfig) -> nn.Module:
    """
    Create the ViT map encoder, loading local weights when ``vit_weights`` is set.

    The variants of :data:`dialoc_ros.model.vit.VARIANTS` are built without timm (the same
    network and names); any other timm name, or original .npz weights, through timm.
    """
    from dialoc_ros.model.vit import VARIANTS, VisionTransformer

    if config.vit in VARIANTS and not config.vit_weights.endswith('.npz'):
        vit = VisionTransformer(config.vit, config.token_hw, config.vit_depth,
                                config.vit_drop_path)
    else:
        import timm

        kwargs = {'pretrained': False, 'num_classes': 0, 'img_size': config.token_hw,
                  'drop_path_rate': config.vit_drop_path}
        if config.vit_depth:
            kwargs['depth'] = config.vit_depth
        vit = timm.create_model(config.vit, **kwargs)
    if config.vit_stem == 'conv' and config.map_detail == 2:
        vit.patch_embed.proj = DetailStem(conv_stem(vit.embed_dim))
        vit.patch_embed.strict_img_size = False       # it takes twice the patches' input
    elif config.vit_stem == 'conv':
        vit.patch_embed.proj = conv_stem(vit.embed_dim)
    elif config.vit_stem == 'resnet':
        vit.patch_embed.proj = resnet_stem(vit.embed_dim)
    if config.vit_weights:
        load_vit_weights(vit, Path(config.vit_weights))
    return vit


def conv_stem(dim: int) -> nn.Sequential:
    """
    Build a convolutional stem to replace the 16 x 16 patch projection (Xiao et al., 2021).

    Four 3 x 3 stride-2 convolutions (BatchNorm, ReLU) and a 1 x 1 projection give the same
    14 x 14 x C grid. Early convolutions make a ViT trained from scratch on few maps learn far
    faster; pre-trained ViT weights load for every layer but this stem.
    """
    widths = [3, dim // 8, dim // 4, dim // 2, dim]
    layers: list[nn.Module] = []
    for c_in, c_out in zip(widths[:-1], widths[1:]):
        layers += [nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False),
                   nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers, nn.Conv2d(dim, dim, 1))


class DetailStem(nn.Module):
    """
    The conv stem on a map at twice its resolution (``model.map_detail=2``), the same tokens out.

    The stem reads the map averaged 2 x 2 (the input it was made for) and, on extra input
    channels, a fine-detail branch: one 4 x 4 stride-2 convolution over the full resolution
    (BatchNorm, ReLU), down to the stem's. A window's colour on one room's wall or a door's
    swing is a pixel or two at 224 rows and blurs into the next room's; at 448 it is not. The
    extra channels' weights in the stem start at zero, so a stem loaded from a 1x model first
    computes what it did (``adapt``), and training opens the branch. The branch works at the
    stem's resolution, not the map's, so it costs a fraction of the stem.
    """

    def __init__(self, stem: nn.Sequential, channels: int = 16):
        super().__init__()
        self.detail = nn.Sequential(
            nn.Conv2d(3, channels, 4, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(channels), nn.ReLU(inplace=True))
        first = stem[0]
        wide = nn.Conv2d(3 + channels, first.out_channels, first.kernel_size, first.stride,
                         first.padding, bias=False)
        with torch.no_grad():
            wide.weight.zero_()
            wide.weight[:, :3] = first.weight
        stem[0] = wide
        self.stem = stem

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Map [B, 3, 2H, 2W] to the stem's [B, C, H / 16, W / 16]."""
        return self.stem(torch.cat([F.avg_pool2d(x, 2), self.detail(x)], 1))

    def open_branch(self, share: float) -> None:
        """Start the stem's detail-input weights at random, ``share`` of the colour spread."""
        weight = self.stem[0].weight
        with torch.no_grad():
            spread = float(weight[:, :3].std())
            weight[:, 3:] = torch.randn_like(weight[:, 3:]) * (share * spread)

    def opening(self) -> dict[str, float]:
        """Return the mean |weight| of the stem's first convolution on colour and detail inputs."""
        weight = self.stem[0].weight.detach()
        return {'colour': round(float(weight[:, :3].abs().mean()), 5),
                'detail': round(float(weight[:, 3:].abs().mean()), 5)}

    def adapt(self, state: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
        """
        Fit a plain conv stem's weights (``prefix`` + ``N.*``) into this one, in a ViT state.

        The stem's weights move under ``stem.``, its first convolution gains the detail
        channels at zero, and the branch keeps this module's weights. A state saved from a
        DetailStem is returned as it is.
        """
        if any(k.startswith(prefix + 'stem.') for k in state):
            return state
        own = {prefix + k: v for k, v in self.state_dict().items()}
        out = {k: v for k, v in state.items() if not k.startswith(prefix)}
        for k, v in state.items():
            if k.startswith(prefix):
                out[prefix + 'stem.' + k[len(prefix):]] = v
        first = prefix + 'stem.0.weight'
        if first in out and out[first].shape[1] == 3:
            wide = torch.zeros_like(own[first])
            wide[:, :3] = out[first]
            out[first] = wide
        out.update({k: v for k, v in own.items() if k.startswith(prefix + 'detail.')})
        return out


def resnet_stem(dim: int) -> nn.Sequential:
    """
    Build a hybrid ViT's stem: ResNet18 up to layer2 (1/8, 128 channels), then a stride-2 conv.

    This is LingUNet's image encoder followed by one 3 x 3 stride-2 convolution to the ViT width,
    so the 14 x 14 x C token grid starts from the same convolutional features as the baseline
    (the hybrid R+ViT of Dosovitskiy et al., 2021, with a shallower ResNet).
    """
    return nn.Sequential(*resnet_stages(), nn.Conv2d(128, dim, 3, stride=2, padding=1))


def load_vit_weights(vit: nn.Module, path: Path) -> None:
    """
    Load ViT weights from a local .npz (original ViT), .safetensors or torch file.

    A dialoc_ros checkpoint works too: its ViT's weights are taken (``vit.`` keys).
    """
    if not path.is_file():
        raise FileNotFoundError(f'model.vit_weights: {path} not found')
    if path.suffix == '.npz':
        vit.load_pretrained(str(path))
        return
    if path.suffix == '.safetensors':
        from safetensors.torch import load_file

        state = load_file(str(path))
    else:
        with torch.serialization.safe_globals([torch.torch_version.TorchVersion]):
            state = torch.load(path, map_location='cpu', weights_only=True)
        state = state.get('state_dict', state.get('model', state))
        if any(k.startswith('vit.') for k in state):   # a dialoc_ros checkpoint: its ViT
            state = {k[4:]: v for k, v in state.items() if k.startswith('vit.')}
    # A conv or ResNet stem keeps its weights only from a file made for the same stem (such as
    # `dialoc pretrain`'s); an original ViT's 16 x 16 patch projection does not fit it.
    if isinstance(vit.patch_embed.proj, DetailStem):   # a 1x conv stem grows the branch
        state = vit.patch_embed.proj.adapt(state, 'patch_embed.proj.')
    own = vit.state_dict()
    stem = [k for k in own if k.startswith('patch_embed.proj.')]
    conv = isinstance(vit.patch_embed.proj, (nn.Sequential, DetailStem))
    keep_stem = not conv or all(k in state and state[k].shape == own[k].shape for k in stem)
    state = {k: v for k, v in state.items() if not k.startswith('head.') and
             (keep_stem or not k.startswith('patch_embed.proj.'))}
    if 'pos_embed' in state and state['pos_embed'].shape != vit.pos_embed.shape:
        from timm.layers import resample_abs_pos_embed

        state['pos_embed'] = resample_abs_pos_embed(
            state['pos_embed'], vit.patch_embed.grid_size,
            num_prefix_tokens=vit.num_prefix_tokens)
    result = vit.load_state_dict(state, strict=False)
    missing = [k for k in result.missing_keys if keep_stem or k not in stem]
    if missing:
        raise ValueError(f'model.vit_weights: {path} lacks {len(missing)} weights '
                         f'of {type(vit).__name__} (first: {missing[0]}); is it a '
                         'checkpoint of the same ViT variant?')


class FusionBlock(nn.Module):
    """Self-attention over the state, cross-attention to the turn's text, feed-forward."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float, dropout: float):
        super().__init__()
        self.norm_self = nn.LayerNorm(dim)
        self.self_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.norm_cross = nn.LayerNorm(dim)
        self.cross_attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.norm_ff = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.ff = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Dropout(dropout),
                                nn.Linear(hidden, dim), nn.Dropout(dropout))

    def forward(self, state: torch.Tensor, text: torch.Tensor, text_mask: torch.Tensor
                ) -> torch.Tensor:
        """Update ``state`` [B, M, C] with ``text`` [B, N, C] (``text_mask`` True on tokens)."""
        x = self.norm_self(state)
        state = state + self.self_attn(x, x, x, need_weights=False)[0]
        x = self.norm_cross(state)
        state = state + self.cross_attn(x, text, text, attn_mask=self.padding_mask(x, text_mask),
                                        need_weights=False)[0]
        return state + self.ff(self.norm_ff(state))

    def padding_mask(self, x: torch.Tensor, text_mask: torch.Tensor) -> torch.Tensor:
        """
        Return the cross-attention's additive mask [B * heads, M, N]: -inf on padded tokens.

        The same sums as ``key_padding_mask=~text_mask`` (outputs and gradients bit-identical),
        but torch checks a key_padding_mask's shape with its symbolic-shape machinery, whose
        first use imports sympy: 30 MB more in every process that runs a turn.
        """
        heads, m, n = self.cross_attn.num_heads, x.shape[1], text_mask.shape[1]
        blocked = torch.zeros(text_mask.shape, dtype=x.dtype, device=x.device)
        blocked = blocked.masked_fill(~text_mask, float('-inf'))
        return blocked[:, None, None, :].expand(-1, heads, m, -1).reshape(-1, m, n)

    def make_identity(self) -> None:
        """Zero the three residual branches' last layers, so the block passes its state on."""
        for layer in (self.self_attn.out_proj, self.cross_attn.out_proj, self.ff[3]):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)


class HeatmapHead(nn.Module):
    """Conv and transposed conv from the G x G' token grid to a 4G x 4G' map of logits."""

    def __init__(self, dim: int, channels: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(dim, channels, 3, padding=1), nn.GELU(),
            nn.ConvTranspose2d(channels, channels, 4, stride=2, padding=1), nn.GELU(),
            nn.ConvTranspose2d(channels, max(channels // 2, 4), 4, stride=2, padding=1),
            nn.GELU(),
            nn.Conv2d(max(channels // 2, 4), 1, 1))

    def forward(self, state: torch.Tensor, grid: tuple[int, int],
                gate: RoomGate | None = None, cells: torch.Tensor | None = None
                ) -> torch.Tensor:
        """
        Map state tokens [B, M, C] to logits [B, 4G, 4G'] (M = G * G', ``grid`` (G, G')).

        With a ``gate`` (``model.room_head``), its room-aligned term on the last features is
        added, from the map's ``cells`` (:meth:`RoomGate.cells`).
        """
        b, _, c = state.shape
        x = state.transpose(1, 2).reshape(b, c, *grid)
        if gate is None:
            return self.net(x).squeeze(1)
        features = self.net[:-1](x)
        return self.net[-1](features).squeeze(1) + gate(features, cells, grid)


class RoomGate(nn.Module):
    """
    The head's room-aligned term (``model.room_head``): evidence that follows room walls.

    Each cell of the 4G x 4G' heatmap gains sum_k f_k * r_k, f the head's last features there
    (the turn's, read from the state) and r a 1 x 1 embedding of the cell's room: its type as
    the room reader names it, its furniture as the object reader does (when the model has it)
    and whether the cell is in a room at all. The embedding starts at zero, so the model starts
    as it was. The cells travel with the map tokens (:meth:`cells`), 4 x 4 of them per token.
    """

    def __init__(self, channels: int, classes: int, kinds: int):
        super().__init__()
        self.classes, self.kinds = classes, kinds
        self.embed = nn.Conv2d(classes + kinds + 1, channels, 1)
        nn.init.zeros_(self.embed.weight)
        nn.init.zeros_(self.embed.bias)

    def cells(self, rooms: torch.Tensor) -> torch.Tensor:
        """Room facts int64 [B, K, 4G, 4G'] (``room_input``) to token extras [B, M, width]."""
        hot = F.one_hot(rooms[:, 4].clamp(min=0), self.classes).permute(0, 3, 1, 2)
        parts = [hot, rooms[:, 5:5 + self.kinds].clamp(min=0), (rooms[:, 3:4] > 0)]
        x = torch.cat([part.float() for part in parts], 1)
        return F.pixel_unshuffle(x, 4).flatten(2).transpose(1, 2)

    def forward(self, features: torch.Tensor, cells: torch.Tensor, grid: tuple[int, int]
                ) -> torch.Tensor:
        """Return the term [B, 4G, 4G'] for the head's ``features`` [B, F, 4G, 4G'], ``cells``."""
        b = features.shape[0]
        x = F.pixel_shuffle(cells.transpose(1, 2).reshape(b, -1, *grid), 4)
        return (features * self.embed(x.to(features.dtype))).sum(1)


class DiaLoc(TurnByTurn):
    """DiaLoc-e, DiaLoc-i or single-shot DiaLoc, by ``config.mode``."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.vit = build_vit(config)
        dim = self.vit.embed_dim
        self.text_proj = nn.Sequential(nn.Linear(config.text_dim, dim), nn.LayerNorm(dim))
        self.fusion = nn.ModuleList(
            FusionBlock(dim, config.fusion_heads, config.fusion_mlp_ratio, config.dropout)
            for _ in range(config.fusion_depth))
        # Phi ends with a LayerNorm so that S keeps unit scale: without it V * S_{t-1}
        # compounds and the state grew about 2x per turn, flattening later beliefs.
        self.fusion_norm = nn.LayerNorm(dim)
        self.head = HeatmapHead(dim, config.head_channels)
        self.plain = None
        if config.plain_map:
            self.plain = nn.Linear(dim, dim)
            self.start_plain()
        if config.accumulate == 'bayes':
            self.motion = MotionGate(dim, config.motion_kernel)
        self.room_writer = RoomWriter(dim) if config.room_facts else None
        self.room_pool = RoomPool(dim) if config.room_pool else None
        self.room_reader = self.room_type_writer = None
        if config.room_types:
            from dialoc_ros.model.room_reader import frozen_reader

            self.room_reader = frozen_reader('type', config.room_reader, 'model.room_reader')
            self.room_type_writer = CellWriter(dim, (len(ROOM_CLASSES),))
        self.room_object_reader = self.room_object_writer = None
        if config.room_objects:
            from dialoc_ros.model.room_reader import frozen_reader, OBJECT_KINDS

            self.room_object_reader = frozen_reader('objects', config.room_object_reader,
                                                    'model.room_object_reader')
            self.room_object_writer = CellWriter(dim, (2,) * len(OBJECT_KINDS))
        self.lidar_room_reader = self.lidar_object_reader = None
        if config.lidar_readers:     # the same readers, for lidar maps (rooms.is_lidar_map)
            from dialoc_ros.model.room_reader import frozen_reader

            self.lidar_room_reader = frozen_reader('type', config.lidar_room_reader,
                                                   'model.lidar_room_reader')
            if config.room_objects:
                self.lidar_object_reader = frozen_reader('objects', config.lidar_object_reader,
                                                         'model.lidar_object_reader')
        self.room_gate = None
        if config.room_head:
            from dialoc_ros.model.room_reader import OBJECT_KINDS

            self.room_gate = RoomGate(max(config.head_channels // 2, 4), len(ROOM_CLASSES),
                                      len(OBJECT_KINDS) if config.room_objects else 0)

    def load_shallower(self, state: dict[str, torch.Tensor], depth: int) -> None:
        """
        Load the weights of the same model with ``depth`` fusion blocks (fewer than this one's).

        The blocks it lacks come after its own and start as the identity, so the grown model
        computes what the loaded one did, and training then shapes the new blocks.
        """
        if not 0 < depth < len(self.fusion):
            raise ValueError(f'a model of {len(self.fusion)} fusion blocks loads one of 1 to '
                             f'{len(self.fusion) - 1}, not {depth}')
        result = self.load_state_dict(state, strict=False)
        new = tuple(f'fusion.{i}.' for i in range(depth, len(self.fusion)))
        if result.unexpected_keys or any(not k.startswith(new) for k in result.missing_keys):
            raise ValueError('the weights are not those of this model with fewer fusion blocks')
        for block in list(self.fusion)[depth:]:
            block.make_identity()

    def start_plain(self) -> None:
        """Zero the plain map path A, so that the model computes what it did without it."""
        nn.init.zeros_(self.plain.weight)
        nn.init.zeros_(self.plain.bias)

    def encode_map(self, maps: torch.Tensor) -> torch.Tensor:
        """Encode maps [B, 3, rows, cols] (normalised) to patch tokens V [B, M, C]."""
        tokens = self.vit.forward_features(maps)
        return tokens[:, self.vit.num_prefix_tokens:]

    def with_rooms(self, tokens: torch.Tensor, rooms: torch.Tensor | None) -> torch.Tensor:
        """
        Add the room facts parsed from the map (``model.room_facts``) to its tokens V.

        ``rooms`` int64 [B, 4, 5 or 5 + kinds, 4G, 4G'] (``room_reader.room_input``); a
        model without room facts returns ``tokens`` as they are and ignores it.
        """
        if self.room_writer is None:
            return tokens
        if rooms is None or rooms.numel() == 0:
            raise ValueError('model.room_facts: this model needs the room facts of its map '
                             '(room_reader.room_input), and none were given')
        out = tokens + self.room_writer(rooms).to(tokens.dtype)
        if self.room_pool is not None:
            out = out + self.room_pool(tokens, rooms).to(tokens.dtype)
        if self.room_type_writer is not None:
            if rooms.shape[1] < 5:
                raise ValueError("model.room_types: the room facts lack the rooms' types "
                                 "(room_reader.room_input with the model's room_reader)")
            out = out + self.room_type_writer(rooms[:, 4:5]).to(tokens.dtype)
        if self.room_object_writer is not None:
            kinds = len(self.room_object_writer.sizes)
            if rooms.shape[1] < 5 + kinds:
                raise ValueError("model.room_objects: the room facts lack the rooms' furniture "
                                 "(room_reader.model_room_input with the model's readers)")
            out = out + self.room_object_writer(rooms[:, 5:5 + kinds]).to(tokens.dtype)
        if self.room_gate is not None:     # the cells ride after the tokens' channels
            out = torch.cat([out, self.room_gate.cells(rooms).to(out.dtype)], -1)
        return out

    def _split(self, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Split encoded map tokens into the tokens V and the room gate's cells (or None)."""
        if self.room_gate is None:
            return v, None
        dim = self.vit.embed_dim
        return v[..., :dim], v[..., dim:]

    def map_encoder(self) -> nn.Module:
        """Return the ViT."""
        return self.vit

    def initial_state(self, v: torch.Tensor):
        """Return S_0 (ones for DiaLoc-e, V for DiaLoc-i and single-shot), with B_0 if Bayes."""
        v = self._split(v)[0]
        s0 = self.explicit_start(v)
        if self.config.accumulate != 'bayes':
            return s0
        rows, cols = self.vit.patch_embed.grid_size
        return s0, v.new_zeros(v.shape[0], 4 * rows, 4 * cols)

    def step(self, v: torch.Tensor, state, text: torch.Tensor, text_mask: torch.Tensor):
        """Advance the state by one turn; ``text`` [B, N, text_dim] are encoder features."""
        return self.step_evidence(v, state, text, text_mask)[0]

    def step_evidence(self, v: torch.Tensor, state, text: torch.Tensor, text_mask: torch.Tensor):
        """:meth:`step`, with the Bayes filter's evidence E_t of the turn (logits [B, H, W])."""
        s, belief = state if self.config.accumulate == 'bayes' else (state, None)
        v, cells = self._split(v)
        x = self.explicit_input(v, s) if self.config.state_input else v
        if self.plain is not None:
            x = x + self.plain(v)
        t = self.text_proj(text)
        for block in self.fusion:
            x = block(x, t, text_mask)
        s = self.fusion_norm(x)
        if belief is None:
            return s, None
        evidence = floor_evidence(self.head(s, self.vit.patch_embed.grid_size, self.room_gate,
                                            cells), self.config.evidence_floor)
        return (s, self.motion(belief, t, text_mask) + evidence), evidence

    def heatmap(self, state) -> torch.Tensor:
        """Read a state as heatmap logits [B, H, W]."""
        if self.config.accumulate == 'bayes':
            return state[1]
        return self.head(state, self.vit.patch_embed.grid_size)


def use_evidence_floor(model: TurnByTurn, config: Config, eps: float) -> Config:
    """Give a loaded Bayes model the robust update's floor ``eps`` (no weights change)."""
    model_config = replace(config.model, evidence_floor=eps)     # checks eps and the model
    model.config = model_config
    return replace(config, model=model_config)


def floor_evidence(evidence: torch.Tensor, eps: float) -> torch.Tensor:
    """
    Apply the robust update: evidence logits [B, H, W] to log(eps + (1 - eps) exp(E - max E)).

    Every cell keeps at least ``eps`` of the best cell's likelihood, so a turn that contradicts
    the truth lowers it by at most log(1 / eps) and a later turn can bring it back. ``eps`` 0
    returns ``evidence`` itself.
    """
    if not eps:
        return evidence
    peak = evidence.detach().flatten(1).amax(-1)[:, None, None]
    return torch.logaddexp(torch.full_like(evidence, math.log(eps)),
                           math.log1p(-eps) + (evidence - peak))


class MotionGate(nn.Module):
    """
    The Bayes filter's motion step: B -> keep * ((1 - spread) * B + spread * dilate(B)).

    keep and spread come from the turn's mean text token. They start near keep = 1, spread = 0
    (no motion), so an untrained gate multiplies the turns' evidence as a static filter does.
    """

    def __init__(self, dim: int, kernel: int):
        super().__init__()
        self.kernel = kernel
        self.gate = nn.Linear(dim, 2)
        nn.init.zeros_(self.gate.weight)
        with torch.no_grad():
            self.gate.bias.copy_(torch.tensor([4.0, -4.0]))

    def forward(self, belief: torch.Tensor, text: torch.Tensor, text_mask: torch.Tensor
                ) -> torch.Tensor:
        """Move ``belief`` [B, H, W] (log space) by the turn ``text`` [B, N, C]."""
        m = text_mask.unsqueeze(-1).to(text.dtype)
        pooled = (text * m).sum(1) / m.sum(1).clamp(min=1.0)
        keep, spread = torch.sigmoid(self.gate(pooled)).unbind(-1)
        # Centre the log-belief first so that the decay shrinks its contrasts, not a constant.
        centred = belief - belief.flatten(1).logsumexp(-1)[:, None, None]
        # A square window's maximum is the maximum along its rows of the maxima along its
        # columns: two 1-D passes (2k comparisons a cell) give the k x k pass's values exactly.
        k, pad = self.kernel, self.kernel // 2
        dilated = F.max_pool2d(F.max_pool2d(centred[:, None], (k, 1), stride=1, padding=(pad, 0)),
                               (1, k), stride=1, padding=(0, pad))[:, 0]
        mixed = (1 - spread)[:, None, None] * centred + spread[:, None, None] * dilated
        return keep[:, None, None] * mixed
