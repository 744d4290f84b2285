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
The paper's tables from trained runs: the comparison table and the ablations, as Markdown.

Each run folder holds ``config.json`` and ``best.pt``. Its evaluation on valSeen and valUnseen
is read from ``RUN/eval/<split>_<mode>_<style>/metrics.json`` when present and made otherwise
(by :func:`dialoc_ros.model.evaluate.evaluate`). Multi-shot models are scored after the last
turn of the iterative run, single-shot models on the whole dialog; every run is paired against
the first single-shot one, and the other DiaLoc runs against the first DiaLoc run (LE and Acc5
differences on the same episodes, 95 % bootstrap intervals). Each row gives the budget the
run was trained with: its epochs and the training minutes its ``log.jsonl`` records (validation
excluded; wall-clock, so they depend on the machine and its load). Ablation tables compare runs
that differ from the first DiaLoc run in exactly one of the ablated settings.
"""

from __future__ import annotations

from dataclasses import asdict
import json
from pathlib import Path
from typing import Any, Sequence

from dialoc_ros.data.way import WayDataset

SPLITS = ('valSeen', 'valUnseen')
ABLATIONS = (('model', 'fusion_depth', 'fusion depth'), ('model', 'mode', 'e vs i'),
             ('train', 'alpha', 'decay alpha'), ('train', 'beta', 'auxiliary beta'),
             ('train', 'paraphrase_p', 'paraphrase augmentation'),
             ('train', 'sigma_m', 'target sigma (m)'),
             ('model', 'vit_stem', 'ViT stem (patch projection, convolutional or ResNet)'),
             ('model', 'map_width', 'map columns (0 = square, map_size)'),
             ('model', 'map_detail', 'map read at 1x or 2x through a detail branch'),
             ('train', 'epochs', 'training epochs'),
             ('train', 'seed', 'training seed (run-to-run noise)'),
             ('model', 'vit_weights', 'ViT weights (none: from scratch)'),
             ('train', 'encoder_lr_scale', 'map encoder learning rate (share of train.lr; '
              '0: frozen)'))


def run_name(config) -> str:
    """Name a run's model as the paper does: DiaLoc-e, LingUNet-i, LingUNet (single)."""
    base = 'DiaLoc' if config.model.arch == 'dialoc' else 'LingUNet'
    return base if config.model.mode == 'single' else f'{base}-{config.model.mode}'


def eval_dir(run: Path, config, split: str, style: str = 'floorplan', decode: str = 'argmax'
             ) -> Path:
    """Return the folder under ``run`` that caches its evaluation on ``split``."""
    suffix = '' if decode == 'argmax' else f'_{decode}'
    return run / 'eval' / f'{split}_{_eval_mode(config)}_{style}{suffix}'


def _eval_mode(config) -> str:
    """Single-shot models are scored on the whole dialog, the others turn by turn."""
    return 'single' if config.model.mode == 'single' else 'multi'


def run_metrics(run: Path, data: Path, split: str, style: str = 'floorplan',
                device: str = 'cpu', progress: bool = True, decode: str = 'argmax'
                ) -> dict[str, Any]:
    """Return (and cache in the run) the metrics of ``run``'s best checkpoint on ``split``."""
    from dialoc_ros.model import checkpoint

    import hashlib

    config = checkpoint.config_of(run / 'best.pt')
    out = eval_dir(run, config, split, style, decode)
    digest = hashlib.sha256((run / 'best.pt').read_bytes()).hexdigest()[:16]
    if (out / 'metrics.json').is_file() and (out / 'predictions.json').is_file():
        try:                                      # reused while best.pt is the same file
            cached = json.loads((out / 'metrics.json').read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            cached = {}                           # a cut-off write: evaluate again
        if isinstance(cached, dict) and cached.get('checkpoint_sha256') == digest \
                and cached.get('data') == str(data) and cached.get('decode', 'argmax') == decode:
            return cached
    from dialoc_ros.model.evaluate import evaluate
    from dialoc_ros.model.text import text_cache_dir

    model, config, _ = checkpoint.load(run / 'best.pt', device=device)
    metrics = evaluate(model, config, data, split, out, mode=_eval_mode(config), style=style,
                       device=device, figures=False, cache_dir=text_cache_dir(),
                       progress=progress, decode=decode)
    metrics.update(checkpoint_sha256=digest, data=str(data))
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=1) + '\n')
    return metrics


def train_seconds(run: Path) -> float | None:
    """
    Return the training seconds logged in ``RUN/log.jsonl`` (validation excluded).

    None when the run has no log or no epoch in it records its time. A resumed run appends to
    the same log, so the sum covers every session; an epoch stopped part-way is not logged.
    """
    log = run / 'log.jsonl'
    if not log.is_file():
        return None
    seconds = []
    for number, line in enumerate(log.read_text(encoding='utf-8').splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as e:
            raise ValueError(f'{log}:{number}: not a JSON record ({e.msg})') from None
        if isinstance(record, dict) and record.get('epoch_seconds') is not None:
            seconds.append(float(record['epoch_seconds']))
    return sum(seconds) if seconds else None


def pretraining(config) -> dict[str, Any] | None:
    """
    Describe the ViT weights a run started from: None when it trained from scratch.

    Otherwise ``{'weights': PATH, 'seconds': S}``, S from the ``summary.json`` that
    ``dialoc pretrain`` wrote beside the weights (None when the weights came from elsewhere).
    """
    weights = config.model.vit_weights
    if not weights:
        return None
    try:
        summary = json.loads((Path(weights).parent / 'summary.json').read_text(encoding='utf-8'))
        seconds = float(summary['seconds'])
    except (OSError, ValueError, KeyError, TypeError):
        seconds = None
    return {'weights': weights, 'seconds': seconds}


def episode_errors(run: Path, config, dataset: WayDataset, split: str,
                   decode: str = 'argmax') -> list[float]:
    """Return the final errors (m) of ``run``'s cached predictions on ``split``, in order."""
    from dialoc_ros.data.scoring import read_predictions, score_episodes

    path = eval_dir(run, config, split, decode=decode) / 'predictions.json'
    return [s.error_m for s in score_episodes(dataset, dataset.episodes(split),
                                              read_predictions(path), str(path))]


def _paired_cell(summary: dict[str, float]) -> str:
    return f'{summary["mean"]:+.2f} [{summary["low"]:+.2f}, {summary["high"]:+.2f}]'


def paired_section(reference, others, dataset: WayDataset, decode: str = 'argmax'
                   ) -> tuple[str, dict[str, dict[str, Any]]]:
    """
    Return the paired comparison of ``others`` against ``reference``: Markdown and figures.

    Each run's LE and Acc@5 minus ``reference``'s on the same episodes, with 95 % bootstrap
    intervals, as a Markdown section, and the differences themselves keyed by run folder.
    ``reference`` and ``others`` are entries of :func:`make_tables` (run, config, ...).
    """
    from dialoc_ros.data.scoring import paired_difference

    def errors(entry) -> dict[str, list[float]]:
        return {s: episode_errors(entry[0], entry[1], dataset, s, decode) for s in SPLITS}

    base = errors(reference)
    diffs, rows = {}, []
    for entry in others:
        mine = errors(entry)
        diffs[str(entry[0])] = {s: paired_difference(base[s], mine[s]) for s in SPLITS}
        rows.append([f'{run_name(entry[1])} ({entry[0].name})'] + [
            _paired_cell(cell) for d in (diffs[str(entry[0])][s] for s in SPLITS)
            for cell in (d['le_m'], d['acc_pct']['5'])])
    header = ['model'] + [f'{s} {c}' for s in SPLITS for c in ('LE diff (m)', 'Acc5 diff')]
    name = f'{run_name(reference[1])} ({reference[0].name})'
    text = '\n'.join([
        f'## Paired differences against {name}', '',
        f'Each run minus {name} on the same episodes: the mean, and in brackets the central '
        '95 % of 2000 bootstrap resamples of the episodes. LE below 0 and Acc5 above 0 favour '
        'the run; an interval that holds 0 is within the noise of this many episodes.', '',
        _table(header, rows)])
    return text, diffs


def _budget(config, seconds: float | None) -> list[str]:
    minutes = '-' if seconds is None else f'{seconds / 60:.0f}'
    pre = pretraining(config)
    if pre is not None:
        minutes += ' + pre-trained' if pre['seconds'] is None else \
            f' + {pre["seconds"] / 60:.0f} pre-training'
    return [str(config.train.epochs), minutes]


def _flat(config) -> dict[tuple[str, str], Any]:
    """Return every setting of ``config`` keyed by (section, name)."""
    return {(section, k): v for section in ('model', 'train')
            for k, v in asdict(getattr(config, section)).items()}


def _cells(metrics: dict[str, Any]) -> list[str]:
    f = metrics['final']
    return [f'{f["le_m"]:.2f}', f'{f["acc_pct"]["0"]:.2f}', f'{f["acc_pct"]["5"]:.2f}']


def _table(header: Sequence[str], rows: list[list[str]]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines)


def chance_rows(dataset: WayDataset) -> list[list[str]]:
    """Rows of the random-node and map-centre baselines."""
    from dialoc_ros.data.baselines import baseline_predictions
    from dialoc_ros.data.scoring import score_predictions

    rows = []
    for name, label in (('random', 'random node'), ('center', 'map centre')):
        row = ['chance', label, '-', '-']
        for split in SPLITS:
            episodes = dataset.episodes(split)
            m = score_predictions(dataset, episodes, baseline_predictions(dataset, episodes,
                                                                          name))
            row += _cells(m)
        rows.append(row)
    return rows


def make_tables(runs: Sequence[Path], data: Path, out: Path, device: str = 'cpu',
                progress: bool = True, decode: str = 'argmax') -> str:
    """
    Write ``tables.md`` (and ``tables.json``) under ``out``; return the Markdown.

    The models' beliefs become waypoints by ``decode`` (the paper's argmax by default); the
    chance rows predict waypoints directly.
    """
    from dialoc_ros.model import checkpoint

    header = ['setting', 'model', 'epochs', 'train min'] + [
        f'{s} {c}' for s in SPLITS for c in ('LE', 'Acc0', 'Acc5')]
    entries = []
    for run in runs:
        run = Path(run)
        config = checkpoint.config_of(run / 'best.pt')
        metrics = {s: run_metrics(run, data, s, device=device, progress=progress,
                                  decode=decode) for s in SPLITS}
        entries.append((run, config, metrics, train_seconds(run)))
    dataset = WayDataset(data)
    rows = chance_rows(dataset)
    for run, config, metrics, seconds in sorted(entries,
                                                key=lambda e: e[1].model.mode != 'single'):
        setting = 'single-shot' if config.model.mode == 'single' else 'multi-shot'
        rows.append([setting, f'{run_name(config)} ({run.name})', *_budget(config, seconds)]
                    + [c for s in SPLITS for c in _cells(metrics[s])])
    title = 'floor given' + ('' if decode == 'argmax' else f', decoded by {decode}')
    parts = [f'## Comparison ({title})', '', _table(header, rows)]
    paired: dict[str, dict[str, Any]] = {}
    singles = [e for e in entries if e[1].model.mode == 'single']
    if singles and len(entries) > 1:
        paired_text, paired = paired_section(
            singles[0], [e for e in entries if e is not singles[0]], dataset, decode)
        parts += ['', paired_text]
    dialoc_runs = [e for e in entries if e[1].model.arch == 'dialoc'
                   and e[1].model.mode != 'single']
    # The other DiaLoc runs against the first (DiaLoc-i against DiaLoc-e, an ablation), paired.
    paired_dialoc: dict[str, dict[str, Any]] = {}
    if len(dialoc_runs) > 1:
        paired_text, paired_dialoc = paired_section(dialoc_runs[0], dialoc_runs[1:], dataset,
                                                    decode)
        parts += ['', paired_text]

    if dialoc_runs:
        ref = dialoc_runs[0]
        ref_flat = _flat(ref[1])
        diffs = [(e, {k for k, v in _flat(e[1]).items() if v != ref_flat[k]})
                 for e in dialoc_runs[1:]]
        for section, name, title in ABLATIONS:
            group = [ref] + [e for e, diff in diffs if diff == {(section, name)}]
            rows = [[str(getattr(getattr(c, section), name)) or 'none',
                     f'{run_name(c)} ({r.name})',
                     *_budget(c, seconds)] + [x for s in SPLITS for x in _cells(m[s])]
                    for r, c, m, seconds in group]
            parts += ['', f'## Ablation: {title}', '']
            if len(group) > 1:
                parts.append(_table([f'{section}.{name}'] + header[1:], rows))
            else:
                parts.append(f'(no run differs from {ref[0].name} in {section}.{name} alone)')
    text = '\n'.join(parts) + '\n'
    out.mkdir(parents=True, exist_ok=True)
    (out / 'tables.md').write_text(text, encoding='utf-8')
    (out / 'tables.json').write_text(json.dumps(
        [{'run': str(r), 'name': run_name(c), 'config': c.to_dict(),
          'train_seconds': seconds, 'pretraining': pretraining(c),
          **{s: m[s]['final'] for s in SPLITS},
          **({'paired': paired[str(r)]} if str(r) in paired else {}),
          **({'paired_dialoc': paired_dialoc[str(r)]} if str(r) in paired_dialoc else {})}
         for r, c, m, seconds in entries], indent=1) + '\n')
    return text
