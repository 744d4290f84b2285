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
The LingUNet baselines (Hahn et al. 2020, as in Graph_LED), single-shot and multi-shot.

The map goes through ResNet18 up to layer2 (128 channels at 1/8 resolution), giving F. The text
(token features of the frozen text encoder) goes through a 1-layer BiLSTM, mean-pooled. The U:
three 5x5 stride-2 conv blocks, each output modulated (residually) by a 1x1 kernel made from a
slice of the text vector, then three transposed-conv blocks with skip concatenation back to F's
resolution, giving the hidden map H1, and a 1x1 head to logits (log-softmax over the map in the
loss).

- LingUNet (single-shot): the whole dialog, with its speaker markers, as one token sequence.
- LingUNet-e (multi-shot): at turn t the U runs on F * H1_{t-1} (H1_0 = 1).
- LingUNet-i (multi-shot): at turn t the U runs on H1_{t-1} (H1_0 = F).
"""

from __future__ import annotations

from dialoc_ros.model.base import resnet_stages, TurnByTurn
from dialoc_ros.model.config import ModelConfig
import torch
from torch import nn
import torch.nn.functional as F


class TextLSTM(nn.Module):
    """A 1-layer BiLSTM over token features, mean-pooled over the real tokens."""

    def __init__(self, in_dim: int, hidden: int):
        super().__init__()
        self.lstm = nn.LSTM(in_dim, hidden, batch_first=True, bidirectional=True)

    def forward(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Pool ``tokens`` [B, N, D] (``mask`` True on tokens) into [B, 2 * hidden]."""
        lengths = mask.sum(1).clamp(min=1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(tokens, lengths, batch_first=True,
                                                   enforce_sorted=False)
        out, _ = self.lstm(packed)
        out, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True,
                                                  total_length=tokens.shape[1])
        m = mask[:, :out.shape[1], None].float()
        return (out * m).sum(1) / m.sum(1).clamp(min=1.0)


class LingUNetCore(nn.Module):
    """The language-conditioned U over a feature map."""

    def __init__(self, in_channels: int, channels: int, text_dim: int, levels: int = 3):
        super().__init__()
        self.levels = levels
        self.channels = channels
        self.down = nn.ModuleList(
            nn.Sequential(nn.Conv2d(in_channels if i == 0 else channels, channels, 5,
                                    stride=2, padding=2),
                          nn.BatchNorm2d(channels), nn.LeakyReLU(0.1))
            for i in range(levels))
        self.slice = text_dim // levels
        self.kernels = nn.ModuleList(nn.Linear(self.slice, channels * channels)
                                     for _ in range(levels))
        self.up = nn.ModuleList(
            nn.ConvTranspose2d(channels if i == levels - 1 else 2 * channels,
                               in_channels if i == 0 else channels, 5, stride=2, padding=2)
            for i in range(levels))
        self.up_norm = nn.ModuleList(nn.BatchNorm2d(in_channels if i == 0 else channels)
                                     for i in range(levels))

    def forward(self, features: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """Return the hidden map H1 with ``features``' shape [B, C_in, h, w]."""
        skips, sizes = [], []
        x = features
        for i, down in enumerate(self.down):
            sizes.append(x.shape[-2:])
            x = down(x)
            k = self.kernels[i](text[:, i * self.slice:(i + 1) * self.slice])
            k = F.normalize(k, dim=1).view(-1, self.channels, self.channels)
            x = x + torch.einsum('boc,bchw->bohw', k, x)         # per-sample 1x1 conv
            skips.append(x)
        for i in reversed(range(self.levels)):
            if i != self.levels - 1:
                x = torch.cat([x, skips[i]], dim=1)
            x = self.up[i](x, output_size=sizes[i])
            x = F.leaky_relu(self.up_norm[i](x), 0.1)
        return x


class LingUNet(TurnByTurn):
    """LingUNet (mode 'single'), LingUNet-e (mode 'e') or LingUNet-i (mode 'i')."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.image = resnet_stages()
        self.text = TextLSTM(config.text_dim, config.lingunet_lstm)
        self.core = LingUNetCore(128, config.lingunet_channels, 2 * config.lingunet_lstm)
        self.out = nn.Conv2d(128, 1, 1)

    def encode_map(self, maps: torch.Tensor) -> torch.Tensor:
        """Return the image features F [B, 128, h/8, w/8] (computed once per map)."""
        return self.image(maps)

    def map_encoder(self) -> nn.Module:
        """Return the ResNet18 stages."""
        return self.image

    def initial_state(self, f: torch.Tensor) -> torch.Tensor:
        """Return H1_0: ones for LingUNet-e, F for LingUNet-i and single-shot."""
        return self.explicit_start(f)

    def step(self, f: torch.Tensor, state: torch.Tensor, text: torch.Tensor,
             text_mask: torch.Tensor) -> torch.Tensor:
        """Advance the hidden map by one turn."""
        x = self.explicit_input(f, state)
        return self.core(x, self.text(text, text_mask))

    def heatmap(self, state: torch.Tensor) -> torch.Tensor:
        """Read a hidden map as heatmap logits [B, h, w]."""
        return self.out(state).squeeze(1)
