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

"""The paper's evaluation figures: CMC, LE per turn, confidence per turn, qualitative strips."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from dialoc_ros.data.figures import belief_colormap
from dialoc_ros.data.way import map_to_rgb, WayDataset
import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def plot_cmc(curves: dict[str, dict[str, list[float]]], path: Path) -> None:
    """Plot Acc@k against k (metres) for one or more named CMC curves."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for name, cmc in curves.items():
        ax.plot(cmc['k_m'], cmc['acc_pct'], marker='.', label=name)
    ax.set(xlabel='k (m)', ylabel='Acc@k (%)', title='CMC', xlim=(0, 20), ylim=(0, 100))
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_per_turn(by_length: dict[str, Any], key: str, ylabel: str, path: Path) -> None:
    """Plot a per-turn value (``le_m`` or ``confidence``) grouped by dialog length T."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for length, entry in by_length.items():
        if key in entry:
            ax.plot(range(1, int(length) + 1), entry[key], marker='o',
                    label=f'T={length} (n={entry["num_episodes"]})')
    ax.set(xlabel='turn', ylabel=ylabel, title=f'{ylabel} after each turn')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_against_ceiling(per_turn: dict[str, list], path: Path) -> None:
    """Plot Acc@5 after each turn for named series (model, ceiling, centre), None skipped."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    styles = {'ceiling': {'color': 'k', 'linestyle': '--'}, 'centre': {'color': 'grey'}}
    for name, values in per_turn.items():
        turns = [t + 1 for t, v in enumerate(values) if v is not None]
        ax.plot(turns, [v for v in values if v is not None], marker='o', label=name,
                **styles.get(name, {}))
    ax.set(xlabel='after turn', ylabel='Acc@5 (%)', ylim=(0, 100),
           title='Acc@5 per turn against the ceiling')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_strip(dataset: WayDataset, belief, style: str, path: Path) -> None:
    """Plot the map with the ground truth, then the belief after each turn over the map."""
    plt = _pyplot()
    e = belief.episode
    rgb = map_to_rgb(dataset.load_map(e.scan, e.final.floor, style))
    turns = len(belief.probabilities)
    fig, axes = plt.subplots(1, turns + 1, figsize=(3.2 * (turns + 1), 2.3))
    axes = np.atleast_1d(axes)
    x, y = e.final.pixel_xy
    axes[0].imshow(rgb)
    axes[0].plot([x], [y], marker='*', color='red', markersize=12)
    axes[0].set_title(f'episode {e.episode_id}: ground truth', fontsize=8)
    first = e.num_turns - turns
    for k in range(turns):
        ax = axes[k + 1]
        ax.imshow(rgb)
        ax.imshow(belief.probabilities[k], cmap=belief_colormap(), alpha=0.55,
                  extent=(0, rgb.shape[1], rgb.shape[0], 0), interpolation='bilinear')
        gx, gy = e.turn_location(first + k).pixel_xy
        ax.plot([gx], [gy], marker='*', color='white', markersize=10, markeredgecolor='k')
        ax.set_title(f'after turn {first + k + 1}: p(gt) {belief.confidences[k]:.3f}',
                     fontsize=8)
    for ax in axes:
        ax.axis('off')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_figures(out: Path, metrics: dict[str, Any], beliefs: Sequence, dataset: WayDataset,
                  style: str, strips: int = 4) -> list[Path]:
    """
    Write cmc.png, le_per_turn.png, confidence_per_turn.png and qualitative strips.

    With the benchmark's facts (``metrics['ceiling']``), also ceiling_per_turn.png.
    """
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / 'cmc.png']
    plot_cmc({f'{metrics.get("arch", "")}-{metrics.get("model_mode", "")}': metrics['cmc']},
             paths[0])
    by_length = metrics.get('per_turn', {}).get('by_dialog_length', {})
    if by_length:
        paths += [out / 'le_per_turn.png', out / 'confidence_per_turn.png']
        plot_per_turn(by_length, 'le_m', 'LE (m)', paths[1])
        plot_per_turn(by_length, 'confidence', 'p at ground truth', paths[2])
    ceiling = metrics.get('ceiling')
    if ceiling:
        paths.append(out / 'ceiling_per_turn.png')
        plot_against_ceiling({'model': ceiling['per_turn']['acc5_pct'],
                              'ceiling': ceiling['per_turn']['ceiling_acc5_pct'],
                              'centre': ceiling['per_turn']['centre_acc5_pct']}, paths[-1])
    longest = sorted(beliefs, key=lambda b: -len(b.probabilities))[:strips]
    for b in longest:
        path = out / f'qualitative_{b.episode.episode_id}.png'
        plot_strip(dataset, b, style, path)
        paths.append(path)
    return paths
