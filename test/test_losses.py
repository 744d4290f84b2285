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

"""The DiaLoc losses against hand-computed values."""

import math

from dialoc_ros.model.losses import (
    aux_loss, dialoc_loss, gaussian_target, kl_loss, multishot_loss, TRUNCATE_SIGMAS,
    turn_weights)
import pytest
import torch


def test_gaussian_target_sums_to_one_and_peaks_at_the_centre():
    """Check normalisation, the peak cell and the truncation at 3 sigma."""
    center = torch.tensor([[0.25, 0.75]])
    sigma = torch.tensor([[0.05, 0.1]])
    t = gaussian_target(center, sigma, (20, 40))
    assert t.shape == (1, 20, 40)
    assert t.sum().item() == pytest.approx(1.0, abs=1e-6)
    row, col = divmod(int(t.argmax()), 40)
    assert (row, col) in ((14, 9), (14, 10), (15, 9), (15, 10))
    # Cell (r, c) centre at ((c + .5) / 40, (r + .5) / 20); beyond 3 sigma it is zero.
    u = (torch.arange(40) + 0.5) / 40
    far = ((u - 0.25) / 0.05).abs() > TRUNCATE_SIGMAS
    assert (t[0, 15, far] == 0).all()
    assert (t[0, 15, ~far] > 0).all()


def test_gaussian_target_ratio_of_two_cells():
    """Check exp(-d^2 / 2) between the centre cell and its neighbour, by hand."""
    t = gaussian_target(torch.tensor([[0.5 + 0.5 / 10, 0.5 + 0.5 / 10]]),
                        torch.tensor([[0.1, 0.1]]), (10, 10))
    # The centre sits on cell (5, 5); cell (5, 6) is 0.1 away along u, i.e. one sigma.
    assert (t[0, 5, 6] / t[0, 5, 5]).item() == pytest.approx(math.exp(-0.5), rel=1e-5)


def test_gaussian_target_outside_every_cell_is_one_hot():
    """Check a sigma too small for any cell centre still gives a valid target."""
    t = gaussian_target(torch.tensor([[0.51, 0.52]]), torch.tensor([[1e-6, 1e-6]]), (4, 4))
    assert t.sum().item() == pytest.approx(1.0)
    assert t[0, 2, 2].item() == 1.0


def test_kl_by_hand():
    """Check KL(target || softmax) on two-cell heatmaps computed by hand."""
    logits = torch.tensor([[[0.0, 0.0]]])
    assert kl_loss(logits, torch.tensor([[[1.0, 0.0]]])).item() == pytest.approx(math.log(2))
    logits = torch.tensor([[[math.log(3.0), 0.0]]])
    expected = 0.5 * math.log(0.5 / 0.75) + 0.5 * math.log(0.5 / 0.25)
    assert kl_loss(logits, torch.tensor([[[0.5, 0.5]]])).item() == pytest.approx(expected)
    same = torch.tensor([[[0.2, -1.0], [0.5, 2.0]]])
    assert kl_loss(same, torch.softmax(same.flatten(), 0).view(1, 2, 2)).item() == \
        pytest.approx(0.0, abs=1e-6)


def test_turn_weights_decay():
    """Check alpha^(T - t) / T, with 0^0 = 1 and padded turns at zero."""
    w = turn_weights(torch.tensor([3, 1]), 4, 0.5)
    assert w[0].tolist() == pytest.approx([0.25 / 3, 0.5 / 3, 1 / 3, 0.0])
    assert w[1].tolist() == pytest.approx([1.0, 0.0, 0.0, 0.0])
    assert turn_weights(torch.tensor([3]), 3, 0.0)[0].tolist() == pytest.approx([0, 0, 1 / 3])
    assert turn_weights(torch.tensor([2]), 2, 1.0)[0].tolist() == pytest.approx([0.5, 0.5])


def test_multishot_loss_by_hand():
    """Check L_ms on a two-turn dialog whose per-turn KLs are log 2 and 0."""
    target = torch.tensor([1.0, 0.0]).view(1, 1, 1, 2).repeat(1, 2, 1, 1)
    logits = torch.tensor([[0.0, 0.0], [30.0, -30.0]]).view(1, 2, 1, 2)
    loss = multishot_loss(logits, target, torch.tensor([2]), alpha=0.5)
    assert loss.item() == pytest.approx((0.5 * math.log(2) + 1.0 * 0.0) / 2, abs=1e-6)
    assert multishot_loss(logits, target, torch.tensor([2]), alpha=0.0).item() == \
        pytest.approx(0.0, abs=1e-6)


def test_aux_loss_by_hand():
    """Check MSE(sigmoid(H) * (target > 0), target) averaged over cells, turns, batch."""
    target = torch.tensor([1.0, 0.0]).view(1, 1, 1, 2)
    logits = torch.zeros(1, 1, 1, 2)
    # sigmoid(0) = 0.5 on the masked cell: ((0.5 - 1)^2 + (0 - 0)^2) / 2 = 0.125
    assert aux_loss(logits, target, torch.tensor([1])).item() == pytest.approx(0.125)
    two = torch.cat([target, target], 1)
    padded = torch.cat([logits, torch.full_like(logits, 9.0)], 1)
    assert aux_loss(padded, two, torch.tensor([1])).item() == pytest.approx(0.125)


def test_total_loss_adds_beta_times_aux():
    """Check L = L_ms + beta * L_aux and the logged parts."""
    torch.manual_seed(0)
    logits = torch.randn(2, 3, 4, 4)
    targets = gaussian_target(torch.rand(6, 2), torch.full((6, 2), 0.2), (4, 4)).view(2, 3, 4, 4)
    n = torch.tensor([3, 2])
    total, parts = dialoc_loss(logits, targets, n, alpha=0.3, beta=2.0)
    ms = multishot_loss(logits, targets, n, 0.3)
    aux = aux_loss(logits, targets, n)
    assert total.item() == pytest.approx((ms + 2.0 * aux).item(), rel=1e-6)
    assert parts['ms'] == pytest.approx(ms.item()) and parts['aux'] == pytest.approx(aux.item())


def test_evidence_loss_weighs_every_turn_and_adds_with_gamma():
    """Check L_ev: every turn of a dialog alike (whatever alpha), added to L as gamma * L_ev."""
    from dialoc_ros.model.losses import evidence_loss, kl_loss

    torch.manual_seed(2)
    logits, evidence = torch.randn(2, 3, 6, 6), torch.randn(2, 3, 6, 6)
    targets = torch.softmax(torch.randn(2, 3, 36), -1).view(2, 3, 6, 6)
    alone = torch.softmax(torch.randn(2, 3, 36), -1).view(2, 3, 6, 6)
    n = torch.tensor([3, 2])
    kl = kl_loss(evidence, alone)
    expected = (kl[0].sum() / 3 + kl[1, :2].sum() / 2) / 2
    assert evidence_loss(evidence, alone, n).item() == pytest.approx(expected.item(), rel=1e-5)
    base, _ = dialoc_loss(logits, targets, n, alpha=0.0, beta=0.0)
    total, parts = dialoc_loss(logits, targets, n, 0.0, 0.0, evidence, alone, gamma=0.5)
    assert total.item() == pytest.approx(base.item() + 0.5 * expected.item(), rel=1e-5)
    assert parts['ev'] == pytest.approx(expected.item(), rel=1e-5)
    with pytest.raises(ValueError, match='evidence'):
        dialoc_loss(logits, targets, n, 0.0, 0.0, None, None, gamma=0.5)


def test_consistent_target_gives_each_point_the_same_mass():
    """Check the posterior target: two far points half the mass each, padding ignored."""
    from dialoc_ros.model.losses import belief_target, consistent_target

    points = torch.tensor([[[0.25, 0.25], [0.75, 0.75], [0.0, 0.0]]])
    mask = torch.tensor([[True, True, False]])
    t = consistent_target(points, mask, torch.tensor([[0.05, 0.05]]), (40, 40))
    assert t.sum().item() == pytest.approx(1.0, abs=1e-5)
    assert t[0, :20, :20].sum().item() == pytest.approx(0.5, abs=1e-4)
    assert t[0, 20:, 20:].sum().item() == pytest.approx(0.5, abs=1e-4)
    assert t[0, :3, :3].sum().item() == 0.0            # the masked point at (0, 0) adds none
    # Mixed with the truth at the first point: 0.25 + 0.75 / 2 there, 0.75 / 2 at the other.
    mixed = belief_target(points[:, 0], torch.tensor([[0.05, 0.05]]), (40, 40),
                          points, mask, truth_weight=0.25)
    assert mixed[0, :20, :20].sum().item() == pytest.approx(0.625, abs=1e-4)
    # Without consistent points the target is the truth's Gaussian alone.
    alone = belief_target(points[:, 0], torch.tensor([[0.05, 0.05]]), (40, 40),
                          points, torch.zeros_like(mask), truth_weight=0.25)
    assert alone[0, :20, :20].sum().item() == pytest.approx(1.0, abs=1e-5)
