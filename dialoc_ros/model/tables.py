"""
The paper's tables from trained runs: the comparison table and the ablations, as Markdown.

Each run folder holds ``config.json`` and ``best.pt``. Its evaluation on valSeen and valUnseen
is read from ``RUN/eval/<split>_<mode>_<style>/metrics.json`` when present and made otherwise
(by :func:`dialoc_ros.model.evaluate.evaluate`). Multi-shot models are scored after the last
turn of the iterative run, single-shot models on the whole dialog. Each row gives the budget the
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
             ('train', 'epochs', 'training epochs'))


def run_name(config) -> str:
    """Name a run's model as the paper does: DiaLoc-e, LingUNet-i, LingUNet (single)."""
    base = 'DiaLoc' if config.model.arch == 'dialoc' else 'LingUNet'
    return base if config.model.mode == 'single' else f'{base}-{config.model.mode}'


def run_metrics(run: Path, data: Path, split: str, style: str = 'floorplan',
                device: str = 'cpu', progress: bool = True, decode: str = 'argmax'
                ) -> dict[str, Any]:
    """Return (and cache in the run) the metrics of ``run``'s best checkpoint on ``split``."""
    from dialoc_ros.model import checkpoint

    import hashlib

    config = checkpoint.config_of(run / 'best.pt')
    mode = 'single' if config.model.mode == 'single' else 'multi'
    suffix = '' if decode == 'argmax' else f'_{decode}'
    out = run / 'eval' / f'{split}_{mode}_{style}{suffix}'
    digest = hashlib.sha256((run / 'best.pt').read_bytes()).hexdigest()[:16]
    if (out / 'metrics.json').is_file():          # reused while best.pt is the same file
        cached = json.loads((out / 'metrics.json').read_text())
        if cached.get('checkpoint_sha256') == digest and cached.get('data') == str(data) \
                and cached.get('decode', 'argmax') == decode:
            return cached
    from dialoc_ros.model.evaluate import evaluate

    model, config, _ = checkpoint.load(run / 'best.pt', device=device)
    metrics = evaluate(model, config, data, split, out, mode=mode, style=style, device=device,
                       figures=False, cache_dir=Path('cache'), progress=progress,
                       decode=decode)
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


def _budget(config, seconds: float | None) -> list[str]:
    return [str(config.train.epochs), '-' if seconds is None else f'{seconds / 60:.0f}']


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


def chance_rows(data: Path) -> list[list[str]]:
    """Rows of the random-node and map-centre baselines."""
    from dialoc_ros.data.baselines import baseline_predictions
    from dialoc_ros.data.scoring import score_predictions

    dataset = WayDataset(data)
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
    rows = chance_rows(data)
    for run, config, metrics, seconds in sorted(entries,
                                                key=lambda e: e[1].model.mode != 'single'):
        setting = 'single-shot' if config.model.mode == 'single' else 'multi-shot'
        rows.append([setting, f'{run_name(config)} ({run.name})', *_budget(config, seconds)]
                    + [c for s in SPLITS for c in _cells(metrics[s])])
    title = 'floor given' + ('' if decode == 'argmax' else f', decoded by {decode}')
    parts = [f'## Comparison ({title})', '', _table(header, rows)]

    dialoc_runs = [e for e in entries if e[1].model.arch == 'dialoc'
                   and e[1].model.mode != 'single']
    if dialoc_runs:
        ref = dialoc_runs[0]
        ref_flat = _flat(ref[1])
        diffs = [(e, {k for k, v in _flat(e[1]).items() if v != ref_flat[k]})
                 for e in dialoc_runs[1:]]
        for section, name, title in ABLATIONS:
            group = [ref] + [e for e, diff in diffs if diff == {(section, name)}]
            rows = [[str(getattr(getattr(c, section), name)), f'{run_name(c)} ({r.name})',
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
          'train_seconds': seconds, **{s: m[s]['final'] for s in SPLITS}}
         for r, c, m, seconds in entries], indent=1) + '\n')
    return text
