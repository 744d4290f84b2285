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
DiaLoc's map encoder: the plain ViT of the timm variants it names, without importing timm.

timm's VisionTransformer (class token, pre-norm blocks, LayerNorm eps 1e-6, exact GELU, biased
query/key/value) is what DiaLoc's map encoder is; this module is that network for the variants
in :data:`VARIANTS`, with timm's module and parameter names, so every checkpoint loads either
way and the outputs are timm's (a test compares them). Importing timm costs the node about
150 MB and a second: it pulls in torchvision, and torchvision torch's compiler stack. Other
variants, and original .npz ViT weights, still go through timm (``dialoc.build_vit``).
"""

from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F

# name: (embed_dim, depth, num_heads), all with 16 x 16 patches.
VARIANTS = {'vit_tiny_patch16_224': (192, 12, 3), 'vit_small_patch16_224': (384, 12, 6),
            'vit_base_patch16_224': (768, 12, 12)}
PATCH = 16


class PatchEmbed(nn.Module):
    """The patch projection (``proj``, replaceable by a stem) and the token grid it gives."""

    def __init__(self, img_size: tuple[int, int], dim: int):
        super().__init__()
        self.img_size = tuple(img_size)
        self.grid_size = (self.img_size[0] // PATCH, self.img_size[1] // PATCH)
        self.num_patches = self.grid_size[0] * self.grid_size[1]
        self.strict_img_size = True
        self.proj: nn.Module = nn.Conv2d(3, dim, PATCH, stride=PATCH)
        self.norm = nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        if self.strict_img_size and (h, w) != self.img_size:
            raise ValueError(f'map encoder: input {h} x {w}, the model takes '
                             f'{self.img_size[0]} x {self.img_size[1]}')
        if not self.strict_img_size and (h % PATCH or w % PATCH):
            raise ValueError(f'map encoder: input {h} x {w} is not a multiple of {PATCH}')
        return self.norm(self.proj(x).flatten(2).transpose(1, 2))


class Attention(nn.Module):
    """Multi-head self-attention with one fused query/key/value projection."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.num_heads, self.head_dim = heads, dim // heads
        self.qkv = nn.Linear(dim, dim * 3)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, c = x.shape
        q, k, v = self.qkv(x).reshape(b, n, 3, self.num_heads, self.head_dim) \
            .permute(2, 0, 3, 1, 4).unbind(0)
        x = F.scaled_dot_product_attention(q, k, v)
        return self.proj(x.transpose(1, 2).reshape(b, n, c))


class Mlp(nn.Module):
    """The block's feed-forward part: fc1, GELU, fc2."""

    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    """A pre-norm transformer block, with stochastic depth (``drop_path``) in training."""

    def __init__(self, dim: int, heads: int, drop_path: float = 0.0):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = Attention(dim, heads)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = Mlp(dim, dim * 4)
        self.drop_path = drop_path

    def _drop(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or not self.drop_path:
            return x
        keep = 1.0 - self.drop_path
        mask = x.new_empty((x.shape[0],) + (1,) * (x.ndim - 1)).bernoulli_(keep)
        return x * mask / keep

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self._drop(self.attn(self.norm1(x)))
        return x + self._drop(self.mlp(self.norm2(x)))


class VisionTransformer(nn.Module):
    """timm's plain ViT: ``forward_features`` gives the class and patch tokens, normed."""

    def __init__(self, variant: str, img_size: tuple[int, int], depth: int = 0,
                 drop_path_rate: float = 0.0):
        super().__init__()
        dim, full_depth, heads = VARIANTS[variant]
        depth = depth or full_depth
        self.embed_dim = self.num_features = dim
        self.num_prefix_tokens = 1
        self.patch_embed = PatchEmbed(img_size, dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + self.patch_embed.num_patches, dim))
        rates = torch.linspace(0, drop_path_rate, depth).tolist()
        self.blocks = nn.Sequential(*[Block(dim, heads, r) for r in rates])
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self._init()

    def _init(self) -> None:
        """Initialise as timm does: truncated normal 0.02 Linears, a near-zero class token."""
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.normal_(self.cls_token, std=1e-6)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                nn.init.zeros_(m.bias)

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        x = self.patch_embed(x)
        x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], dim=1) + self.pos_embed
        return self.norm(self.blocks(x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_features(x)[:, 0]
