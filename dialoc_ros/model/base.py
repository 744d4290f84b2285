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
What every localizer model shares: encode the map once, then one state update per turn.

A model implements ``encode_map``, ``initial_state``, ``step`` and ``heatmap``; the turn loop
in :meth:`TurnByTurn.forward` is the same for DiaLoc and LingUNet, and the localizer session
calls the four pieces one turn at a time. The -e/-i state rule and the ResNet stages that both
architectures use live here too; :mod:`dialoc_ros.model.factory` builds a model by name.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
import functools
import sys

from dialoc_ros.model.config import ModelConfig
import torch
from torch import nn


@functools.cache
def cpu_has_bf16() -> bool:
    """Tell whether oneDNN runs bf16 on this CPU in hardware (AVX-512 or newer), not emulated."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


@functools.cache
def _warn_no_bf16() -> None:
    print(f'bf16 autocast: this CPU ({torch.backends.cpu.get_cpu_capability()}) has no native '
          'bf16, where autocast runs about 10 times slower than fp32; running in fp32',
          file=sys.stderr)


def bf16_autocast(wanted: bool, device: torch.device) -> AbstractContextManager:
    """
    Return bf16 autocast for a CPU run when ``wanted``, else a no-op context.

    On a CPU without native bf16 (AVX2 only, say) bf16 is emulated and a training step takes
    about ten times as long as in fp32, so there the run stays in fp32 and says so once.
    """
    if not wanted or device.type != 'cpu':
        return nullcontext()
    if not cpu_has_bf16():
        _warn_no_bf16()
        return nullcontext()
    return torch.autocast('cpu', dtype=torch.bfloat16)


def resnet_stages() -> nn.Sequential:
    """Build ResNet18 up to layer2 (128 channels, 1/8): LingUNet's encoder, DiaLoc's stem."""
    from torchvision.models import resnet18

    r = resnet18(weights=None)
    return nn.Sequential(r.conv1, r.bn1, r.relu, r.maxpool, r.layer1, r.layer2)


class TurnByTurn(nn.Module):
    """Base of the localizer models; ``config.mode`` is 'e', 'i' or 'single'."""

    config: ModelConfig

    @property
    def input_hw(self) -> tuple[int, int]:
        """(rows, cols) of the map the model takes, from its config."""
        return self.config.input_hw

    def encode_map(self, maps: torch.Tensor) -> torch.Tensor:
        """Encode maps [B, 3, rows, cols]; computed once per map."""
        raise NotImplementedError

    def with_rooms(self, tokens: torch.Tensor, rooms: torch.Tensor | None) -> torch.Tensor:
        """Add the map's parsed room facts to its encoding (``model.room_facts``; else none)."""
        return tokens

    def encode(self, maps: torch.Tensor, rooms: torch.Tensor | None = None) -> torch.Tensor:
        """:meth:`encode_map`, then :meth:`with_rooms`: what a turn reads of the map."""
        return self.with_rooms(self.encode_map(maps), rooms)

    def map_encoder(self) -> nn.Module:
        """Return the module that ``encode_map`` runs (DiaLoc's ViT, LingUNet's ResNet)."""
        raise NotImplementedError

    def initial_state(self, encoded: torch.Tensor) -> torch.Tensor:
        """Return the state before the first turn."""
        raise NotImplementedError

    def explicit_start(self, encoded: torch.Tensor) -> torch.Tensor:
        """
        Start the -e/-i state rule: ones for the explicit (-e) models, the encoding itself else.

        DiaLoc-e has S_0 = 1 and LingUNet-e H1_0 = 1; DiaLoc-i, LingUNet-i and single-shot start
        from V (or F).
        """
        return torch.ones_like(encoded) if self.config.mode == 'e' else encoded

    def explicit_input(self, encoded: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Give the -e/-i state rule's step input: V * S_{t-1} explicit (-e), S_{t-1} else."""
        return encoded * state if self.config.mode == 'e' else state

    def step(self, encoded: torch.Tensor, state: torch.Tensor, text: torch.Tensor,
             text_mask: torch.Tensor) -> torch.Tensor:
        """Advance the state by one turn (``text`` [B, N, D] text-encoder features)."""
        raise NotImplementedError

    def step_evidence(self, encoded: torch.Tensor, state, text: torch.Tensor,
                      text_mask: torch.Tensor):
        """:meth:`step`, with the turn's own evidence logits where the model has them (None)."""
        return self.step(encoded, state, text, text_mask), None

    def heatmap(self, state: torch.Tensor) -> torch.Tensor:
        """Read a state as heatmap logits [B, rows, cols]."""
        raise NotImplementedError

    def forward(self, maps: torch.Tensor, texts: torch.Tensor, text_masks: torch.Tensor,
                with_evidence: bool = False, rooms: torch.Tensor | None = None):
        """
        Heatmap logits after each turn, [B, T, rows, cols].

        ``texts`` [B, T, N, D] and ``text_masks`` [B, T, N] hold the turns; a padded turn has
        one True token so that attention stays defined. In single-shot mode T is 1 and the one
        "turn" is the whole dialog. With ``with_evidence``, also each turn's own evidence
        logits [B, T, rows, cols] (the Bayes filter's E_t; None for other models). ``rooms``:
        the map's parsed room facts, for a ``model.room_facts`` model (:meth:`with_rooms`).
        """
        return self.run(self.encode(maps, rooms), texts, text_masks, with_evidence)

    def run(self, encoded: torch.Tensor, texts: torch.Tensor, text_masks: torch.Tensor,
            with_evidence: bool = False):
        """:meth:`forward` on maps already encoded (a frozen encoder's cached output)."""
        state = self.initial_state(encoded)
        out, evidence = [], []
        for t in range(texts.shape[1]):
            state, e = self.step_evidence(encoded, state, texts[:, t], text_masks[:, t])
            out.append(self.heatmap(state))
            evidence.append(e)
        heatmaps = torch.stack(out, dim=1)
        if not with_evidence:
            return heatmaps
        return heatmaps, (torch.stack(evidence, dim=1) if evidence[0] is not None else None)
