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
The DiaLoc losses: a Gaussian target, the single-shot KL, the multi-shot decay, the auxiliary MSE.

Targets are built in normalised map coordinates (u = x / width, v = y / height, both in [0, 1])
so that a point and its sigma survive the anisotropic resize to the heatmap grid and the
geometric augmentations. The Gaussian is truncated at ``TRUNCATE_SIGMAS`` so that the auxiliary
loss' mask ``target > 0`` is its support, then normalised to sum 1.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

TRUNCATE_SIGMAS = 3.0


def gaussian_target(center_uv: torch.Tensor, sigma_uv: torch.Tensor,
                    size_hw: tuple[int, int]) -> torch.Tensor:
    """
    Gaussian heatmaps [B, rows, cols] summing to 1, one per centre.

    ``center_uv`` [B, 2] and ``sigma_uv`` [B, 2] are in normalised coordinates (u along the
    columns, v along the rows); cell (r, c) has its centre at ((c + 0.5) / cols, (r + 0.5) / rows).
    A centre whose truncated Gaussian misses every cell gets its nearest cell as a one-hot.
    """
    rows, cols = size_hw
    v = (torch.arange(rows, dtype=torch.float32, device=center_uv.device) + 0.5) / rows
    u = (torch.arange(cols, dtype=torch.float32, device=center_uv.device) + 0.5) / cols
    du = (u[None, None, :] - center_uv[:, 0, None, None]) / sigma_uv[:, 0, None, None]
    dv = (v[None, :, None] - center_uv[:, 1, None, None]) / sigma_uv[:, 1, None, None]
    d2 = du ** 2 + dv ** 2
    g = torch.exp(-0.5 * d2) * (d2 <= TRUNCATE_SIGMAS ** 2)
    total = g.sum(dim=(1, 2), keepdim=True)
    empty = total.squeeze(-1).squeeze(-1) == 0
    if empty.any():
        r = (center_uv[empty, 1] * rows).long().clamp(0, rows - 1)
        c = (center_uv[empty, 0] * cols).long().clamp(0, cols - 1)
        g[empty] = 0
        g[empty.nonzero().squeeze(1), r, c] = 1.0
        total = g.sum(dim=(1, 2), keepdim=True)
    return g / total


def consistent_target(points_uv: torch.Tensor, mask: torch.Tensor, sigma_uv: torch.Tensor,
                      size_hw: tuple[int, int]) -> torch.Tensor:
    """
    Draw the consistent set as a heatmap [N, rows, cols] summing to 1: a Gaussian per point.

    ``points_uv`` [N, K, 2] (normalised, u along the columns) with ``mask`` [N, K] True on real
    points, ``sigma_uv`` [N, 2]; each point gets the same mass (a uniform belief over the
    waypoints where everything said holds). Gaussians are truncated as in
    :func:`gaussian_target`; a row without points is all zero.
    """
    rows, cols = size_hw
    v = (torch.arange(rows, dtype=torch.float32, device=points_uv.device) + 0.5) / rows
    u = (torch.arange(cols, dtype=torch.float32, device=points_uv.device) + 0.5) / cols
    du = (u[None, None, :] - points_uv[..., 0, None]) / sigma_uv[:, None, 0, None]   # [N,K,C]
    dv = (v[None, None, :] - points_uv[..., 1, None]) / sigma_uv[:, None, 1, None]   # [N,K,R]
    gu = torch.exp(-0.5 * du ** 2) * (du.abs() <= TRUNCATE_SIGMAS)
    gv = torch.exp(-0.5 * dv ** 2) * (dv.abs() <= TRUNCATE_SIGMAS)
    # Each point's Gaussian sums to 1 (or is dropped when it misses every cell).
    norm = gu.sum(-1) * gv.sum(-1)
    weight = mask.float() / norm.clamp(min=1e-12) * (norm > 0)
    g = torch.einsum('nkr,nkc->nrc', gv * weight[..., None], gu)
    total = g.sum(dim=(1, 2), keepdim=True)
    return g / total.clamp(min=1e-12)


def belief_target(center_uv: torch.Tensor, sigma_uv: torch.Tensor, size_hw: tuple[int, int],
                  points_uv: torch.Tensor | None = None, mask: torch.Tensor | None = None,
                  truth_weight: float = 1.0) -> torch.Tensor:
    """
    Make the per-turn target [..., rows, cols]: the true spot's Gaussian, or it and the posterior.

    ``center_uv``/``sigma_uv`` are [..., 2]; with ``points_uv`` [..., K, 2] and ``mask``
    [..., K] (the consistent set), the target is ``truth_weight`` times the Gaussian at the
    true spot plus the rest times :func:`consistent_target`. Rows whose set is empty keep the
    Gaussian alone.
    """
    lead = center_uv.shape[:-1]
    truth = gaussian_target(center_uv.reshape(-1, 2), sigma_uv.reshape(-1, 2), size_hw)
    if points_uv is None or mask is None or truth_weight >= 1.0 or points_uv.shape[-2] == 0:
        return truth.view(*lead, *size_hw)
    post = consistent_target(points_uv.reshape(-1, *points_uv.shape[-2:]),
                             mask.reshape(-1, mask.shape[-1]), sigma_uv.reshape(-1, 2), size_hw)
    has = post.flatten(1).sum(1) > 0
    mixed = torch.where(has[:, None, None], truth_weight * truth + (1 - truth_weight) * post,
                        truth)
    return mixed.view(*lead, *size_hw)


def kl_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """
    KL(target || softmax(logits)) per heatmap: sum target * (log target - log softmax).

    ``logits`` and ``target`` are [..., rows, cols]; returns [...] (no reduction).
    """
    log_p = F.log_softmax(logits.flatten(-2).float(), dim=-1)
    t = target.flatten(-2).float()
    return (torch.xlogy(t, t) - t * log_p).sum(-1)


def turn_weights(num_turns: torch.Tensor, max_turns: int, alpha: float) -> torch.Tensor:
    """
    Multi-shot weights [B, T]: alpha^(T_b - t) / T_b for turns t = 1..T_b, 0 past the dialog.

    alpha = 0 keeps the last turn only (0^0 = 1); alpha = 1 weighs every turn alike.
    """
    t = torch.arange(1, max_turns + 1, device=num_turns.device)[None, :]
    exponent = (num_turns[:, None] - t).float()
    valid = exponent >= 0
    w = torch.where(exponent == 0, torch.ones_like(exponent),
                    torch.full_like(exponent, alpha) ** exponent.clamp(min=0))
    return w * valid / num_turns[:, None].float()


def multishot_loss(logits: torch.Tensor, targets: torch.Tensor, num_turns: torch.Tensor,
                   alpha: float) -> torch.Tensor:
    """
    L_ms = mean over the batch of 1/T sum_t alpha^(T-t) KL(target_t || softmax(H_t)).

    ``logits`` and ``targets`` are [B, T, rows, cols], padded past each dialog's ``num_turns``.
    """
    per_turn = kl_loss(logits, targets)                              # [B, T]
    return (per_turn * turn_weights(num_turns, logits.shape[1], alpha)).sum(1).mean()


def aux_loss(logits: torch.Tensor, targets: torch.Tensor, num_turns: torch.Tensor
             ) -> torch.Tensor:
    """
    L_aux = mean over the batch of 1/T sum_t MSE(sigmoid(H_t) * mask_t, target_t).

    ``mask_t = target_t > 0``; the MSE is the mean over the heatmap's cells.
    """
    t = targets.float()
    mse = ((torch.sigmoid(logits.float()) * (t > 0) - t) ** 2).mean(dim=(-2, -1))  # [B, T]
    steps = torch.arange(logits.shape[1], device=logits.device)[None, :]
    valid = (steps < num_turns[:, None]).float()
    return ((mse * valid).sum(1) / num_turns.float()).mean()


def evidence_loss(evidence: torch.Tensor, targets: torch.Tensor, num_turns: torch.Tensor
                  ) -> torch.Tensor:
    """
    L_ev = mean over the batch of 1/T sum_t KL(alone_t || softmax(E_t)).

    ``evidence`` [B, T, rows, cols] are the Bayes filter's per-turn evidence logits and
    ``targets`` the heatmaps of where each turn's own facts hold. Every turn weighs alike: the
    first turn's evidence is its belief, and a later turn's is what it adds.
    """
    return multishot_loss(evidence, targets, num_turns, alpha=1.0)


def dialoc_loss(logits: torch.Tensor, targets: torch.Tensor, num_turns: torch.Tensor,
                alpha: float, beta: float, evidence: torch.Tensor | None = None,
                evidence_targets: torch.Tensor | None = None, gamma: float = 0.0
                ) -> tuple[torch.Tensor, dict[str, float]]:
    """Return L = L_ms + beta * L_aux (+ gamma * L_ev) and its parts (floats, for the log)."""
    ms = multishot_loss(logits, targets, num_turns, alpha)
    aux = aux_loss(logits, targets, num_turns) if beta else torch.zeros((), device=ms.device)
    total = ms + beta * aux
    parts = {'ms': float(ms.detach()), 'aux': float(aux.detach())}
    if gamma:
        if evidence is None or evidence_targets is None:
            raise ValueError('the evidence loss needs the per-turn evidence and its targets')
        ev = evidence_loss(evidence, evidence_targets, num_turns)
        total = total + gamma * ev
        parts['ev'] = float(ev.detach())
    return total, {'loss': float(total.detach()), **parts}


def floor_loss(logits: torch.Tensor, evidence: torch.Tensor, other_logits: torch.Tensor,
               other_evidence: torch.Tensor, share: torch.Tensor, num_turns: torch.Tensor
               ) -> torch.Tensor:
    """
    L_floor: the floors' log mass after each turn against the consistent waypoints' split.

    The dialog read on the given floor's map (``logits``, ``evidence`` [B, T, rows, cols], the
    Bayes filter's beliefs and per-turn evidence) and on another floor's (``other_*``): each
    floor's log mass after turn t is its summed log Z up to t
    (:func:`dialoc_ros.model.floors.turn_log_evidence`), and the given floor's probability is
    the logistic of the difference. ``share`` [B, T] is the share of the turn's consistent
    waypoints of the two floors that lie on the given one, the target; turns past
    ``num_turns`` and NaN shares count for nothing. Mean binary cross-entropy over the turns
    that count (0 when none does).
    """
    from dialoc_ros.model.floors import turn_log_evidence

    mass = (turn_log_evidence(logits, evidence).cumsum(1)
            - turn_log_evidence(other_logits, other_evidence).cumsum(1))
    steps = torch.arange(logits.shape[1], device=logits.device)[None, :]
    valid = (steps < num_turns[:, None]) & torch.isfinite(share)
    if not valid.any():
        return mass.sum() * 0.0
    return F.binary_cross_entropy_with_logits(mass[valid], share[valid].clamp(0, 1))
