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
The ``dialoc`` command: dataset tools, scoring and the main job.

Each subcommand is a function ``cmd_<name>(args) -> int``; heavy imports happen inside them so
that ``dialoc --help`` stays fast.
"""

from __future__ import annotations

import argparse
from dataclasses import fields, replace
import json
import os
from pathlib import Path
import sys
from typing import Any, Callable, Sequence
import warnings

from dialoc_ros.data.floors import DEFAULT_FLOOR_PICK, FLOOR_PICKS, FLOOR_SELECTIONS
from dialoc_ros.data.scoring import DECODERS
from dialoc_ros.data.way import DEFAULT_MAP_STYLES, MAP_STYLES, parse_map_styles, SPLITS
from dialoc_ros.localizer import (
    DEFAULT_ANSWERS, DEFAULT_CRITERION, DEFAULT_DECODE, DEFAULT_RUNTIME, DEFAULT_START,
    DEFAULT_TEXT_PRECISION, DEFAULT_UPDATE, HORIZONS, RUNTIMES, STARTS, TEXT_PRECISIONS, UPDATES)

# The demo bags live beside the package in a checkout (bags/), else in the working folder.
DEFAULT_BAGS = Path(__file__).resolve().parents[1] / 'bags' \
    if (Path(__file__).resolve().parents[1] / 'bags').is_dir() else Path('bags')


class CliError(Exception):
    """A user-facing error: printed without a traceback, exit status 2."""


def cmd_synth(args: argparse.Namespace) -> int:
    """Generate the synthetic WAY benchmark."""
    from dialoc_ros.data.synth.generate import PRESETS, format_summary, generate

    try:
        styles = parse_map_styles(args.map_styles)
    except ValueError as e:
        raise CliError(f'--map-styles: {e}') from None
    out = Path(args.out)
    if args.only_maps:                  # add styles to an existing root, episodes untouched
        from dialoc_ros.data.synth.restyle import restyle, RestyleError

        try:
            floors = restyle(out, styles, progress=not args.quiet)
        except RestyleError as e:
            raise CliError(str(e)) from None
        print(f'{out}: {", ".join(styles)} written for {floors} floors')
        return 0
    config = PRESETS[args.preset]
    overrides = {f.name: getattr(args, f.name) for f in fields(config)
                 if getattr(args, f.name, None) is not None}
    try:
        config = replace(config, **overrides)
    except ValueError as e:
        raise CliError(str(e)) from None
    if out.exists() and any(out.iterdir()) and not args.force:
        raise CliError(f'{out}: output folder is not empty (use --force to write over it)')
    summary = generate(out, seed=args.seed, config=config, progress=not args.quiet,
                       map_styles=styles)
    print(format_summary(summary))
    return 0


def _episodes(dataset, split: str):
    if split not in SPLITS:
        raise CliError(f'split {split!r}: expected one of {", ".join(SPLITS)}')
    return dataset.episodes(split)


def _select(episodes, ids: Sequence[str] | None, split: str):
    """Keep the episodes named by ``ids`` (all when None), refusing ids not in ``split``."""
    if not ids:
        return episodes
    known = {e.episode_id for e in episodes}
    missing = [i for i in ids if i not in known]
    if missing:
        raise CliError(f'--episodes: {", ".join(missing)} not in {split}')
    return [e for e in episodes if e.episode_id in set(ids)]


def _device(name: str) -> str:
    """Resolve ``--device`` ('auto', 'cpu', 'cuda[:N]') to the device to run on."""
    from dialoc_ros.model.train import pick_device

    return str(pick_device(name))


def cmd_score(args: argparse.Namespace) -> int:
    """Score a predictions file against a split."""
    from dialoc_ros.data.scoring import (
        format_metrics, read_predictions, score_predictions, write_metrics)
    from dialoc_ros.data.way import WayDataset

    dataset = WayDataset(args.data)
    episodes = _episodes(dataset, args.split)
    predictions = read_predictions(args.predictions)
    metrics = score_predictions(dataset, episodes, predictions, where=str(args.predictions))
    metrics['split'] = args.split
    path = write_metrics(args.out, metrics)
    print(format_metrics(metrics, f'{args.split}: {args.predictions}'))
    print(f'wrote {path}')
    return 0


def run_baseline(data: Path | str, split: str, name: str, out: Path | str, seed: int = 0,
                 title: str = '') -> dict:
    """Predict with a baseline, write predictions.json and metrics.json, print the table."""
    from dialoc_ros.data.baselines import baseline_predictions
    from dialoc_ros.data.facts import FactsMissing
    from dialoc_ros.data.scoring import (
        format_metrics, score_predictions, write_metrics, write_predictions)
    from dialoc_ros.data.way import WayDataset

    dataset = WayDataset(data)
    episodes = _episodes(dataset, split)
    try:
        predictions = baseline_predictions(dataset, episodes, name, seed=seed, split=split)
    except FactsMissing as e:
        raise CliError(f'baseline oracle: {e}') from None
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_predictions(out / 'predictions.json', predictions)
    if episodes and episodes[0].final is None:
        print(f'{split} has no ground truth: wrote {out / "predictions.json"} only')
        return {}
    metrics = score_predictions(dataset, episodes, predictions, where=name)
    metrics.update(split=split, baseline=name, seed=seed)
    write_metrics(out, metrics)
    print(format_metrics(metrics, title or f'{name} baseline on {split}'))
    print(f'wrote {out / "predictions.json"} and {out / "metrics.json"}')
    return metrics


def cmd_baseline(args: argparse.Namespace) -> int:
    """Chance-level baselines; with ``--seeds N`` the random one is run N times and averaged."""
    if args.seeds < 1:
        raise CliError(f'--seeds {args.seeds}: expected at least 1')
    if args.seeds == 1:
        run_baseline(args.data, args.split, args.name, args.out, args.seed)
        return 0
    if args.name != 'random':
        raise CliError(f'--seeds {args.seeds}: the {args.name} baseline has no seed; '
                       'only random takes --seeds')
    from dialoc_ros.data.scoring import format_metrics, mean_metrics, write_metrics

    seeds = list(range(args.seed, args.seed + args.seeds))
    runs = [run_baseline(args.data, args.split, args.name, Path(args.out) / f'seed_{s}', s,
                         title=f'random baseline on {args.split}, seed {s}') for s in seeds]
    if not runs[0]:                 # the test split: predictions only
        return 0
    metrics = mean_metrics(runs)
    metrics.update(split=args.split, baseline=args.name, seeds=seeds)
    path = write_metrics(args.out, metrics)
    print(format_metrics(metrics, f'random baseline on {args.split}: mean of {len(seeds)} '
                         f'seeds ({seeds[0]}..{seeds[-1]})'))
    print(f'wrote {path}')
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    """Draw one episode: floor plan with the path, occupancy twin, dialog."""
    from dialoc_ros.data.figures import episode_figure
    from dialoc_ros.data.way import WayDataset

    dataset = WayDataset(args.data)
    episodes = _episodes(dataset, args.split)
    if args.episode is None:
        episode = episodes[0]
    else:
        matches = [e for e in episodes if e.episode_id == args.episode]
        if not matches:
            raise CliError(f'episode {args.episode!r} is not in {args.split}')
        episode = matches[0]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    episode_figure(dataset, episode, dialog=args.dialog).save(out)
    print(f'wrote {out} (episode {episode.episode_id}, scan {episode.scan})')
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Train DiaLoc or a LingUNet baseline from a preset, with overrides."""
    from dialoc_ros.model.config import override, preset
    from dialoc_ros.model.text import follow_text_encoder, text_cache_dir
    from dialoc_ros.model.train import train

    try:
        config = follow_text_encoder(override(preset(args.preset), args.overrides),
                                     args.overrides)
    except ValueError as e:
        raise CliError(str(e)) from None
    summary = train(config, args.data, args.out, resume=args.resume, device=args.device,
                    cache_dir=text_cache_dir(args.cache), progress=not args.quiet)
    print(f'trained {summary["epochs"]} epochs ({summary["steps"]} steps) in '
          f'{summary["seconds"]} s; best checkpoint {Path(args.out) / "best.pt"}')
    return 0


def cmd_average(args: argparse.Namespace) -> int:
    """Average the weights of fine-tunes of one checkpoint into one (a "model soup")."""
    from dialoc_ros.model.checkpoint import average

    if Path(args.out).exists() and not args.force:
        raise CliError(f'--out {args.out}: exists (--force to overwrite)')
    average(args.checkpoints, Path(args.out))
    print(f'wrote {args.out}: the average of {len(args.checkpoints)} checkpoints')
    return 0


def cmd_pretrain(args: argparse.Namespace) -> int:
    """Pre-train DiaLoc's ViT on the maps of new synthetic buildings (room, furniture, colour)."""
    from dialoc_ros.model.config import override, preset, PretrainConfig
    from dialoc_ros.model.pretrain import config_from_args, pretrain

    try:
        run = override(preset(args.preset), args.overrides)
        values = {f.name: getattr(args, f.name) for f in fields(PretrainConfig)}
        if values['bf16'] is None:
            values['bf16'] = run.train.bf16
        config = config_from_args(values)
        model = run.model
        summary = pretrain(model, config, args.out, progress=not args.quiet, resume=args.resume)
    except ValueError as e:
        raise CliError(str(e)) from None
    print(f'pre-trained on {summary["maps"]} maps in {summary["seconds"]} s; held out: '
          f'{summary["final"]["held_out"]}; weights {summary["weights"]} '
          f'(dialoc train --set model.vit_weights={summary["weights"]})')
    return 0


def cmd_room_reader(args: argparse.Namespace) -> int:
    """Train the room reader (or the object reader) on a synthetic root's rooms in --styles."""
    from dialoc_ros.model.room_reader import train_room_reader

    try:
        styles = parse_map_styles(args.styles)
    except ValueError as e:
        raise CliError(f'--styles: {e}') from None
    summary = train_room_reader(args.data, args.out, held_out=args.held_out,
                                buildings=args.buildings or None, epochs=args.epochs,
                                seed=args.seed, threads=args.threads, progress=not args.quiet,
                                target=args.target, styles=styles, init=args.init)
    last = summary['history'][-1]
    if not args.epochs:
        print(f'scored {args.init} on {summary["held_out_rooms"]} rooms: {json.dumps(last)}')
        return 0
    weights = Path(args.out) / 'reader.pt'
    use = f'model.room_types=true --set model.room_reader={weights}' if args.target == 'type' \
        else f'model.room_objects=true --set model.room_object_reader={weights}'
    print(f'trained on {summary["rooms"]} rooms in {summary["seconds"]} s; last epoch: '
          f'{json.dumps(last)}; weights {weights} (dialoc train --set {use})')
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    """Evaluate a checkpoint: predictions, metrics, figures."""
    from dialoc_ros.data.way import WayDataset
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.evaluate import evaluate
    from dialoc_ros.model.text import text_cache_dir

    _select(_episodes(WayDataset(args.data), args.split), args.episodes, args.split)
    episodes = None
    if args.dialogs:                    # a bad dialog file fails before the model loads
        from dialoc_ros.data.handwritten import dialogs_for_eval

        episodes = dialogs_for_eval(args.dialogs, WayDataset(args.data), args.split,
                                    args.swap_dialogs, args.out)
    elif args.swap_dialogs:
        raise CliError('--swap-dialogs swaps the dialogs of a --dialogs FILE; give one')
    device = _device(args.device)        # a bad root, split or episode id fails first
    model, config, _ = checkpoint.load(args.checkpoint, device=device)
    if args.evidence_floor is not None:
        from dialoc_ros.model.dialoc import use_evidence_floor

        try:
            config = use_evidence_floor(model, config, args.evidence_floor)
        except ValueError as e:
            raise CliError(f'--evidence-floor {args.evidence_floor}: {e}') from None
    if args.fact_weight is not None:
        if args.fact_weight and getattr(model, 'fact_reader', None) is None:
            raise CliError(f'--fact-weight {args.fact_weight}: checkpoint {args.checkpoint} '
                           'carries no turn reader (scripts/add_fact_filter.py adds one)')
        try:
            model.config = replace(config.model, fact_weight=args.fact_weight)
        except ValueError as e:
            raise CliError(f'--fact-weight {args.fact_weight}: {e}') from None
        config = replace(config, model=model.config)
    if args.fact_floors is not None:
        model.config = replace(config.model, fact_floors=args.fact_floors == 'on')
        config = replace(config, model=model.config)
    decodes = list(dict.fromkeys(args.decode))
    if args.floors == 'all' and args.floor_pick == 'joint' and decodes[0] != 'acc5':
        raise CliError("--floor-pick joint weighs the acc5 decode's scores; --decode "
                       f'{decodes[0]} has none (give --decode acc5 first)')
    evaluate(model, config, args.data, args.split, args.out, mode=args.mode,
             style=args.map_style, device=device, limit=args.limit,
             cache_dir=text_cache_dir(args.cache), progress=not args.quiet,
             decode=decodes[0] if len(decodes) == 1 else decodes, episodes=episodes,
             episode_ids=args.episodes or (), floors=args.floors,
             text_precision=args.text_precision, floor_pick=args.floor_pick,
             text_runtime=args.text_runtime)
    where = args.out if len(decodes) == 1 else f'{args.out}/{{{",".join(decodes)}}}'
    print(f'wrote {where}/predictions.json, metrics.json and figures')
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Report Acc@5 and share of the ceiling per building family and map style."""
    from dialoc_ros.data.report import format_report, generalization_report

    report = generalization_report(args.data, args.runs)
    _print_and_write(format_report(report), report, args.out)
    return 0


def _print_and_write(text: str, result: Any, out: str | None) -> None:
    """Print ``text`` and, given ``out``, write ``result`` there as JSON."""
    print(text)
    if out:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=1) + '\n', encoding='utf-8')
        print(f'wrote {path}')


def cmd_compare(args: argparse.Namespace) -> int:
    """Compare two runs' predictions paired, on the episodes they share."""
    from dialoc_ros.data.compare import compare_runs, format_comparison
    from dialoc_ros.data.way import WayDataset

    result = compare_runs(WayDataset(args.data), args.split, args.run_a, args.run_b)
    _print_and_write(format_comparison(result), result, args.out)
    return 0


def cmd_tables(args: argparse.Namespace) -> int:
    """Make the paper's comparison and ablation tables from trained runs."""
    from dialoc_ros.model.tables import make_tables

    print(make_tables([Path(r) for r in args.runs], Path(args.data), Path(args.out),
                      device=_device(args.device), progress=not args.quiet,
                      decode=args.decode))
    print(f'wrote {Path(args.out) / "tables.md"}')
    return 0


def cmd_localize(args: argparse.Namespace) -> int:
    """Localize from a dialog typed at the terminal, one turn per line, on a map file."""
    from dialoc_ros.localizer.terminal import localize

    applied = localize(Path(args.map), sys.stdin, Path(args.out), checkpoint=args.checkpoint,
                       resolution_m=args.resolution,
                       waypoints=Path(args.waypoints) if args.waypoints else None,
                       top_k=args.top_k, device=_device(args.device), decode=args.decode,
                       text_precision=args.text_precision, runtime=args.runtime)
    print(f'{applied} turns applied')
    return 0


def cmd_coop(args: argparse.Namespace) -> int:
    """Play episodes with the simulated observer: chosen, dataset or random questions."""
    from dialoc_ros.localizer.coop import format_coop, play, read_ceiling, read_temperatures

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    ceiling = read_ceiling(args.ceiling, args.turns) if args.ceiling else None
    try:
        temperature = float(args.temperature)
    except ValueError:
        temperature = read_temperatures(args.temperature)
    metrics = play(args.data, args.split, args.turns, args.out, policies=args.policy,
                   checkpoint=args.checkpoint, limit=args.limit, decode=args.decode,
                   seed=args.seed, criterion=args.criterion, prior=args.prior,
                   temperature=temperature, device=args.device,
                   ceiling=ceiling, questions=args.questions or (), progress=not args.quiet,
                   answers=args.answers, update=args.update, start_belief=args.start,
                   horizon=args.horizon)
    print(format_coop(metrics))
    print(f'wrote {args.out}/metrics.json, predictions_*.json, dialogs.json, coop_acc5.png')
    return 0


def cmd_bag_convert(args: argparse.Namespace) -> int:
    """Convert WAY episodes into MCAP rosbag2 bags, one per episode."""
    from dialoc_ros.ros.bags import convert

    paths = convert(args.data, args.split, args.out, limit=args.limit,
                    map_style=args.map_style, episode_ids=args.episodes or (),
                    progress=not args.quiet)
    print(f'wrote {len(paths)} bags under {args.out}')
    return 0


def cmd_bag_replay(args: argparse.Namespace) -> int:
    """Replay episode bags into the localizer node and score its answers."""
    from dialoc_ros.ros.replay import format_summary, play_realtime, replay

    bags = [Path(b) for b in args.bags]
    if args.realtime:
        sent = play_realtime(bags, rate=args.rate, progress=not args.quiet)
        print(f'published {sent} messages from {len(bags)} bags onto the live graph')
        return 0
    if not args.out:
        raise CliError('lock-step replay needs --out (a folder for results and output bags)')
    payload = replay(bags, args.out, checkpoint=args.checkpoint, map_source=args.map_source,
                     progress=not args.quiet, images=args.images, decode=args.decode,
                     floors=args.floors)
    if payload['summary']['episodes']:
        print(format_summary(payload['summary']))
    print(f'wrote {Path(args.out) / "results.json"}, output bags and strips')
    for bag, error in payload['errors'].items():
        print(f'dialoc bag replay: error: {error}', file=sys.stderr)
    return 1 if payload['errors'] else 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Time the per-turn update against recomputation, the node end to end, memory."""
    from dialoc_ros.bench import bench, format_bench

    figures = bench(args.checkpoint, Path(args.data) if args.data else None,
                    node_turns=args.node_turns, repeats=args.repeats,
                    out=Path(args.json) if args.json else None,
                    map_path=Path(args.map) if args.map else None)
    print(format_bench(figures))
    if args.json:
        print(f'wrote {args.json}')
    return 0


def cmd_soak(args: argparse.Namespace) -> int:
    """Play many episodes through one node process; exit 1 if a soak rule was broken."""
    from dialoc_ros.ros.soak import format_soak, soak, SoakError, write_soak

    try:
        result = soak(Path(args.data) if args.data else None, args.episodes, args.checkpoint,
                      warmup=args.warmup, domain_id=args.domain_id, progress=not args.quiet)
    except SoakError as e:
        raise CliError(str(e)) from None
    print(format_soak(result))
    if args.json:
        write_soak(result, args.json)
        print(f'wrote {args.json}')
    return 0 if result.ok else 1


def cmd_demo(args: argparse.Namespace) -> int:
    """
    Run the main job on the embedded defaults: the bundled checkpoint replays the bundled bags.

    The bags are valUnseen episodes of the synthetic benchmark with seed 7 (buildings the
    checkpoint never saw); the replay runs the real localizer node in-process, lock-step.
    """
    from dialoc_ros.model.checkpoint import BUNDLED
    from dialoc_ros.ros.replay import format_summary, replay

    folder = Path(args.bags)
    bags = sorted(p for p in folder.glob('episode_*') if p.is_dir()) if folder.is_dir() else []
    if not bags:
        raise CliError(f'{folder}: no episode bags (episode_*/) here; make them with '
                       'dialoc bag convert, or pass --bags')
    checkpoint = BUNDLED if args.checkpoint == 'default' else args.checkpoint
    print(f'replaying {len(bags)} bags from {folder} with {checkpoint}')
    payload = replay(bags, args.out, checkpoint=args.checkpoint, progress=not args.quiet,
                     decode=args.decode)
    print(format_summary(payload['summary']))
    for episode_id, e in payload['episodes'].items():
        les = ' '.join(f'{t["geodesic_le_m"]:.1f}' for t in e['turns'])
        print(f'  episode {episode_id} ({e["scan"]}): LE per turn (m) {les}')
    print(f'wrote {Path(args.out) / "results.json"}, output bags and overlay strips')
    for error in payload['errors'].values():
        print(f'dialoc demo: error: {error}', file=sys.stderr)
    return 1 if payload['errors'] else 0


def _flag(text: str) -> bool:
    """Read a yes/no option value as ``--set`` does (``config.parse_flag``)."""
    from dialoc_ros.model.config import parse_flag

    try:
        return parse_flag(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _kind(field_type) -> Callable[[str], Any]:
    """Return the argparse ``type=`` of a dataclass field: flags, floats, strings, else ints."""
    if field_type in (bool, 'bool'):
        return _flag
    if field_type in (str, 'str'):
        return str
    if str(field_type).startswith('tuple[str'):     # a comma-separated list
        return lambda text: tuple(t.strip() for t in text.split(',') if t.strip())
    return float if field_type in (float, 'float') else int


# -- options shared by several commands, as argparse parent parsers -------------------------

def _option(*flags: str, **kwargs: Any) -> argparse.ArgumentParser:
    """Return a parent parser that holds one option."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument(*flags, **kwargs)
    return parent


DATA = _option('--data', required=True, help='dataset root (WAY layout)')
OUT = _option('--out', required=True, help='output folder')
SPLIT = _option('--split', required=True, choices=SPLITS, help='split of the dataset')
CHECKPOINT = _option('--checkpoint', default='default',
                     help='checkpoint file, or "default" for the bundled one')
DEVICE = _option('--device', default='auto',
                 help='auto (cuda when there is one, else cpu), cpu, cuda or cuda:N '
                      '(default auto)')
QUIET = _option('--quiet', action='store_true', help='no progress bars')
DECODE = _option('--decode', choices=DECODERS, default='argmax',
                 help="belief to waypoint: argmax (the paper's, default), acc5 (most belief "
                      'within 5 m), le (least expected error) or capped (least expected error '
                      'capped at 7.5 m)')
# What the localizer's pose is taken by (the node's `decode`; dialoc localize, bag replay, demo).
LOCALIZER_DECODE = _option('--decode', choices=DECODERS, default=DEFAULT_DECODE,
                           help=f'belief to pose: {", ".join(DECODERS)} (default '
                                f'{DEFAULT_DECODE}, as the node)')
JSON = _option('--json', help='also write the figures to this JSON file')
CACHE = _option('--cache', default=None,
                help='folder for cached text features (default: $DIALOC_CACHE_DIR, else '
                     '$XDG_CACHE_HOME/dialoc_ros, else ~/.cache/dialoc_ros)')


Subparsers = Any          # argparse's _SubParsersAction, which it does not export


def _command(sub: Subparsers, name: str, func: Callable[[argparse.Namespace], int],
             help_: str, *parents: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add subcommand ``name`` run by ``func`` (its docstring is the description)."""
    p = sub.add_parser(name, help=help_, description=func.__doc__, parents=list(parents))
    p.set_defaults(func=func)
    return p


# -- one function per command: it adds the command's parser --------------------------------

def add_synth(sub: Subparsers) -> None:
    """``dialoc synth``."""
    from dialoc_ros.data.synth.generate import PRESETS, SynthConfig

    p = _command(sub, 'synth', cmd_synth, 'generate a synthetic benchmark in the WAY layout',
                 QUIET)
    p.add_argument('--out', required=True, help='dataset root to write')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--preset', choices=sorted(PRESETS), default='default',
                   help='size preset (default: WAY-sized; tiny is for tests)')
    for f in fields(SynthConfig):
        p.add_argument(f'--{f.name.replace("_", "-")}', dest=f.name, type=_kind(f.type),
                       help=f'override the preset (default preset: {f.default})')
    p.add_argument('--force', action='store_true', help='write into a non-empty folder')
    p.add_argument('--map-styles', default=','.join(DEFAULT_MAP_STYLES), metavar='A,B,...',
                   help=f'map styles to render, of {", ".join(MAP_STYLES)} (default '
                        f'{",".join(DEFAULT_MAP_STYLES)}; docs/benchmark.md)')
    p.add_argument('--only-maps', action='store_true',
                   help="add --map-styles to the existing root --out (its summary.json's seed "
                        'and config), writing nothing else')


def add_score(sub: Subparsers) -> None:
    """``dialoc score``."""
    p = _command(sub, 'score', cmd_score, 'score predictions (LE, Acc@k, CMC, per turn)',
                 DATA, SPLIT)
    p.add_argument('--predictions', required=True,
                   help='{episodeId: {"viewpoint": vp, "turns": [...]}} JSON file')
    p.add_argument('--out', required=True, help='folder for metrics.json')


def add_baseline(sub: Subparsers) -> None:
    """``dialoc baseline``."""
    from dialoc_ros.data.baselines import BASELINES

    p = _command(sub, 'baseline', cmd_baseline,
                 'baselines: random node, map-centre node, or the synthetic benchmark '
                 'ceiling (oracle: the medoid of the waypoints consistent with the dialog)',
                 DATA, SPLIT)
    p.add_argument('name', choices=BASELINES)
    p.add_argument('--out', required=True, help='folder for predictions.json and metrics.json')
    p.add_argument('--seed', type=int, default=0, help='seed of the random baseline')
    p.add_argument('--seeds', type=int, default=1,
                   help='random: run seeds SEED..SEED+N-1 (each in OUT/seed_<s>/) and report '
                        'their mean in OUT/metrics.json (default 1)')


def add_show(sub: Subparsers) -> None:
    """``dialoc show``."""
    p = _command(sub, 'show', cmd_show,
                 'draw an episode (floor plan, occupancy map, path, dialog)', DATA)
    p.add_argument('--split', default='valUnseen', choices=SPLITS,
                   help='split (default valUnseen)')
    p.add_argument('--episode', help='episodeId (default: the first of the split)')
    p.add_argument('--no-dialog', dest='dialog', action='store_false',
                   help='leave the dialog out of the picture (the maps and the path only)')
    p.add_argument('--out', required=True, help='PNG file to write')


def add_train(sub: Subparsers) -> None:
    """``dialoc train`` (``torchrun ... -m dialoc_ros.cli train`` on several processes)."""
    p = _command(sub, 'train', cmd_train,
                 'train DiaLoc-e/-i, single-shot DiaLoc or LingUNet(-e/-i)',
                 DATA, DEVICE, CACHE, QUIET)
    p.add_argument('--preset', default='tiny-cpu', help='tiny-cpu, paper or test')
    p.add_argument('--out', required=True, help='run folder')
    p.add_argument('--set', dest='overrides', action='append', default=[],
                   metavar='SECTION.NAME=VALUE',
                   help='override a setting, e.g. --set train.epochs=3 --set model.mode=i '
                   '(repeatable)')
    p.add_argument('--resume', action='store_true', help='continue from RUN/last.pt')


def add_average(sub: Subparsers) -> None:
    """``dialoc average``."""
    p = _command(sub, 'average', cmd_average,
                 'average the weights of fine-tunes of one checkpoint (a model soup)')
    p.add_argument('checkpoints', nargs='+', metavar='CHECKPOINT',
                   help="two or more checkpoints of one architecture ('default': the bundled)")
    p.add_argument('--out', required=True, help='checkpoint file to write')
    p.add_argument('--force', action='store_true', help='overwrite --out')


def add_pretrain(sub: Subparsers) -> None:
    """``dialoc pretrain``."""
    from dialoc_ros.model.config import PretrainConfig

    p = _command(sub, 'pretrain', cmd_pretrain,
                 "pre-train DiaLoc's ViT on maps of new synthetic buildings", QUIET)
    p.add_argument('--preset', default='tiny-cpu', help='model preset whose ViT to pre-train')
    p.add_argument('--set', dest='overrides', action='append', default=[],
                   metavar='model.NAME=VALUE', help='override a model setting (repeatable)')
    p.add_argument('--out', required=True, help='folder for vit.pt, log.jsonl, summary.json')
    p.add_argument('--resume', action='store_true',
                   help='go on from OUT/state.pt (the same settings; --epochs may grow)')
    for f in fields(PretrainConfig):
        p.add_argument(f'--{f.name.replace("_", "-")}', dest=f.name, type=_kind(f.type),
                       help="(default: the preset's train.bf16)" if f.name == 'bf16'
                       else f'(default {f.default})')


def add_room_reader(sub: Subparsers) -> None:
    """``dialoc room-reader``."""
    p = _command(sub, 'room-reader', cmd_room_reader,
                 "train the room reader that names each room's type from the map", DATA, QUIET)
    p.add_argument('--target', choices=('type', 'objects'), default='type',
                   help='type: the room reader (model.room_types); objects: the object reader '
                   '(model.room_objects), which tells the furniture kinds in each room')
    p.add_argument('--out', required=True, help='folder for reader.pt and summary.json')
    p.add_argument('--held-out', metavar='ROOT',
                   help='a synthetic root whose valUnseen rooms are scored after each epoch')
    p.add_argument('--buildings', type=int, default=0,
                   help='the first N training buildings (default: all)')
    p.add_argument('--epochs', type=int, default=8,
                   help='(default 8; 0 only scores the --init reader on the --held-out root)')
    p.add_argument('--seed', type=int, default=0, help='(default 0)')
    p.add_argument('--threads', type=int, default=0, help="torch threads (default: torch's)")
    p.add_argument('--styles', default=','.join(DEFAULT_MAP_STYLES),
                   help='map styles to train and score on, comma-separated (default '
                   f'{",".join(DEFAULT_MAP_STYLES)})')
    p.add_argument('--init', metavar='PT',
                   help="start from a reader.pt, or from a checkpoint's reader ('default': the "
                   "bundled model's)")


def add_report(sub: Subparsers) -> None:
    """``dialoc report``."""
    p = _command(sub, 'report', cmd_report,
                 'Acc@5 and share of the ceiling per building family and map style', DATA)
    p.add_argument('runs', nargs='+', help='`dialoc eval` output folders (one per map style)')
    p.add_argument('--out', help='also write the report to this JSON file')


def add_compare(sub: Subparsers) -> None:
    """``dialoc compare``."""
    p = _command(sub, 'compare', cmd_compare,
                 'two runs paired on the episodes they share (final error, bootstrap interval)',
                 DATA)
    p.add_argument('run_a', help='a `dialoc eval` output folder or a predictions.json')
    p.add_argument('run_b', help='the run compared with it (b minus a)')
    p.add_argument('--split', default='valUnseen', choices=SPLITS)
    p.add_argument('--out', help='also write the comparison to this JSON file')


def add_eval(sub: Subparsers) -> None:
    """``dialoc eval``."""
    p = _command(sub, 'eval', cmd_eval, 'evaluate a checkpoint (predictions, metrics, figures)',
                 CHECKPOINT, DATA, SPLIT, OUT, DEVICE, CACHE, QUIET)
    p.add_argument('--decode', nargs='+', choices=DECODERS, default=[DEFAULT_DECODE],
                   help=f"belief to waypoint: argmax (the paper's), acc5 (most belief within "
                        f'5 m), le (least expected error) or capped (least expected error capped '
                        f'at 7.5 m); default {DEFAULT_DECODE}, as the node, localize and coop; '
                        'several rules score the same beliefs, each in OUT/<rule>/')
    p.add_argument('--mode', choices=('multi', 'single'), default='multi',
                   help='multi: a prediction after every turn; single: one from the dialog')
    p.add_argument('--map-style', choices=MAP_STYLES, default='floorplan',
                   help='which render of the maps to use')
    p.add_argument('--limit', type=int, default=0, help='only the first N episodes')
    p.add_argument('--episodes', nargs='+', metavar='ID', help='only these episodeIds')
    p.add_argument('--dialogs', metavar='FILE',
                   help="evaluate this file's episodes (WAY schema, buildings of --split) "
                   "instead of the split's; 'handwritten' for the bundled hand-written set")
    p.add_argument('--swap-dialogs', action='store_true',
                   help='control for --dialogs: each episode gets the dialog of another spot '
                   'of the same building, ground truth kept')
    p.add_argument('--floors', choices=FLOOR_SELECTIONS, default='given',
                   help="given: decode on the observer's floor (default); all: one belief over "
                   'every floor of the building, the floor picked from it (docs/ros.md, Floors)')
    p.add_argument('--floor-pick', choices=FLOOR_PICKS, default=DEFAULT_FLOOR_PICK,
                   help='with --floors all: likeliest (the most probable floor, then the decode '
                   'on it) or joint (the floor and waypoint with the most belief within 5 m; '
                   f'acc5 decode only); default {DEFAULT_FLOOR_PICK}')
    p.add_argument('--evidence-floor', type=float, metavar='EPS',
                   help="a Bayes model's robust update: each turn's evidence keeps at least EPS "
                   "of its best cell's (model.evidence_floor; default: the checkpoint's, 0)")
    p.add_argument('--fact-weight', type=float, metavar='W',
                   help="the fact filter's weight (model.fact_weight: each turn's room facts, "
                   'read from its words, matched to the rooms read from the map; default: the '
                   "checkpoint's; 0 is the model alone)")
    p.add_argument('--fact-floors', choices=('on', 'off'),
                   help="with --floors all: on weighs each floor's share by what the fact "
                   "filter says on it (model.fact_floors; default: the checkpoint's)")
    p.add_argument('--text-precision', choices=TEXT_PRECISIONS, default='fp32',
                   help='the text encoder: fp32 (default, as trained) or int8 (attention and '
                   'first feed-forward projection quantised, one turn at a time as a session '
                   f"encodes; the node's default is {DEFAULT_TEXT_PRECISION}; "
                   'docs/performance.md)')
    p.add_argument('--text-runtime', choices=RUNTIMES, default=DEFAULT_RUNTIME,
                   help='what runs the one-turn text pass: auto (ONNX Runtime for int8 where '
                   'installed, as the node), onnxruntime or torch')


def add_tables(sub: Subparsers) -> None:
    """``dialoc tables``."""
    p = _command(sub, 'tables', cmd_tables, "the paper's comparison and ablation tables from runs",
                 DATA, DECODE, DEVICE, QUIET)
    p.add_argument('--runs', nargs='+', required=True, help='run folders (with best.pt)')
    p.add_argument('--out', required=True, help='folder for tables.md')


def add_localize(sub: Subparsers) -> None:
    """``dialoc localize``."""
    p = _command(sub, 'localize', cmd_localize,
                 'localize on a map from turns typed on stdin (no ROS)', CHECKPOINT, DEVICE,
                 LOCALIZER_DECODE)
    p.add_argument('--map', required=True,
                   help='map_server YAML, WAY floor plan PNG, or an image with --resolution')
    p.add_argument('--resolution', type=float, help='metres per pixel of an image map')
    p.add_argument('--waypoints', help='JSON list of [x, y] or lines "x,y" (map frame, m)')
    p.add_argument('--top-k', type=int, default=3, help='hypotheses to print (default 3)')
    p.add_argument('--text-precision', choices=TEXT_PRECISIONS, default=DEFAULT_TEXT_PRECISION,
                   help=f'the text encoder: fp32 or int8 (default {DEFAULT_TEXT_PRECISION}, as '
                   'the node; docs/performance.md)')
    p.add_argument('--runtime', choices=RUNTIMES, default=DEFAULT_RUNTIME,
                   help='what runs a turn: auto (default, as the node: ONNX Runtime where it '
                   "is installed, for the model's step and the int8 text pass), onnxruntime or "
                   'torch')
    p.add_argument('--out', default='runs/localize', help='folder for the overlay PNGs')


def add_bag(sub: Subparsers) -> None:
    """``dialoc bag convert`` and ``dialoc bag replay``."""
    from dialoc_ros.ros.bags import MAP_STYLES as BAG_MAP_STYLES

    bag = sub.add_parser('bag', help='MCAP dialog bags: convert WAY episodes, replay them',
                         description='MCAP rosbag2 bags of WAY episodes.')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True, metavar='BAGCOMMAND')
    p = _command(bag_sub, 'convert', cmd_bag_convert, 'one bag per WAY episode',
                 DATA, SPLIT, QUIET)
    p.add_argument('--out', required=True, help='folder for the bags')
    p.add_argument('--limit', type=int, default=0, help='only the first N episodes')
    p.add_argument('--episodes', nargs='+', metavar='ID', help='only these episodeIds')
    p.add_argument('--map-style', choices=BAG_MAP_STYLES, default='both',
                   help='record one map style (an occupancy kind on /map, a floor-plan kind on '
                        '/map_image) or both: occupancy and floorplan (default both)')
    p = _command(bag_sub, 'replay', cmd_bag_replay, 'play bags into the localizer node, score it',
                 CHECKPOINT, LOCALIZER_DECODE, QUIET)
    p.add_argument('bags', nargs='+', help='episode bag folders')
    p.add_argument('--out', help='folder for results, output bags, strips (lock-step)')
    p.add_argument('--map-source', choices=('image', 'grid'), default='image',
                   help='map the node uses when a bag has both (default image)')
    p.add_argument('--images', action='store_true',
                   help='also record the full-resolution heatmap and overlay images (slower)')
    p.add_argument('--realtime', action='store_true',
                   help="publish onto the live ROS graph with the bag's timing and /clock "
                   '(for a running robot stack) instead of the in-process lock-step replay')
    p.add_argument('--rate', type=float, default=1.0, help='speed factor with --realtime')
    p.add_argument('--floors', action='store_true',
                   help='a bag of a building with several floors runs the node on the map of '
                   'every floor (its floors parameter) and scores the floor it picks '
                   '(docs/ros.md, Floors)')


def add_coop(sub: Subparsers) -> None:
    """``dialoc coop``."""
    p = _command(sub, 'coop', cmd_coop,
                 'cooperative localization: the locator chooses the next question',
                 CHECKPOINT, QUIET)
    p.add_argument('--data', required=True, help='synthetic benchmark root (dialoc synth)')
    p.add_argument('--split', default='valUnseen', choices=SPLITS,
                   help='split (default valUnseen)')
    p.add_argument('--turns', type=int, default=3, help='turns per episode (default 3)')
    p.add_argument('--policy', nargs='+', choices=('chosen', 'dataset', 'random'),
                   default=['chosen', 'dataset', 'random'], help='policies (default: all)')
    p.add_argument('--out', required=True, help='folder for metrics, predictions, figure')
    p.add_argument('--limit', type=int, default=0, help='only the first N episodes')
    p.add_argument('--decode', choices=DECODERS, default=DEFAULT_DECODE,
                   help=f'belief to waypoint, as in dialoc eval (default {DEFAULT_DECODE}, as '
                   'the node and dialoc localize)')
    p.add_argument('--criterion', choices=('entropy', 'acc5'), default=DEFAULT_CRITERION,
                   help='acc5: expected mass within 5 m; entropy: expected entropy drop '
                   f'(default {DEFAULT_CRITERION})')
    p.add_argument('--prior', choices=('frequency', 'em', 'flat'), default='frequency',
                   help="answer prior of the chooser's answer model (default frequency)")
    p.add_argument('--temperature', default='0.5',
                   help='power of the evidence maps in the answer model (default 0.5), or a '
                   'JSON file of them per question kind (scripts/coop_answer_fit.py)')
    p.add_argument('--answers', choices=('evidence', 'map', 'objects'), default=DEFAULT_ANSWERS,
                   help="the chooser's answer model: the model's evidence for every kind; map: "
                   "the map's parse and room reader for doors, window, position and type; "
                   'objects: map, and the object reader for the open, object and has questions'
                   f' (default {DEFAULT_ANSWERS})')
    p.add_argument('--update', choices=UPDATES, default=DEFAULT_UPDATE,
                   help="score an answer by the answer model's posterior (answers), by where "
                   "the model's update would answer, approximated (model) or stepped (step); "
                   f'the last two with the acc5 criterion (default {DEFAULT_UPDATE})')
    p.add_argument('--start', choices=STARTS, default=DEFAULT_START,
                   help='the belief the first question is scored against: flat over the '
                   f"waypoints, or the model's before any turn (default {DEFAULT_START})")
    p.add_argument('--horizon', type=int, choices=HORIZONS, default=HORIZONS[0],
                   help='turns the chooser plans ahead: 1 (the best next question) or 2 (the '
                   'best next question given the best one after it; acc5, answers update)')
    p.add_argument('--seed', type=int, default=0, help="the observer's and random's seed")
    p.add_argument('--ceiling', help='metrics.json whose per-turn Acc@5 is drawn as the ceiling')
    p.add_argument('--questions', nargs='+', metavar='QID',
                   help='only these bank questions for chosen and random (default: all)')
    p.add_argument('--threads', type=int, default=0, help='torch threads (0: its default)')
    p.add_argument('--device', default='cpu', help='cpu or cuda')


def add_bench(sub: Subparsers) -> None:
    """``dialoc bench``."""
    p = _command(sub, 'bench', cmd_bench,
                 'per-turn cost against recomputation, node latency, memory', CHECKPOINT, JSON)
    p.add_argument('--data', help='dataset root for the evaluation throughput (optional)')
    p.add_argument('--node-turns', type=int, default=200, help='turns through the node')
    p.add_argument('--map', help='time the node on this map_server YAML (default: a synthetic '
                   '600 x 400 grid)')
    p.add_argument('--repeats', type=int, default=5, help='repeats per timing')


def add_soak(sub: Subparsers) -> None:
    """``dialoc soak``."""
    p = _command(sub, 'soak', cmd_soak,
                 'endurance: one node process serves many episodes back to back',
                 CHECKPOINT, JSON, QUIET)
    p.add_argument('--episodes', type=int, default=300, help='episodes to play (default 300)')
    p.add_argument('--data', help='dataset root (WAY layout); default: a small synthetic '
                   'benchmark generated for the run')
    p.add_argument('--warmup', type=int, default=20,
                   help='episodes before the reference memory sample (default 20)')
    p.add_argument('--domain-id', type=int, default=71, help='ROS domain of the run')


def add_demo(sub: Subparsers) -> None:
    """``dialoc demo``."""
    p = _command(sub, 'demo', cmd_demo,
                 'the main job: the bundled checkpoint replays the bundled bags',
                 CHECKPOINT, LOCALIZER_DECODE, QUIET)
    p.add_argument('--bags', default=str(DEFAULT_BAGS),
                   help=f'folder of episode bags (default {DEFAULT_BAGS})')
    p.add_argument('--out', default='runs/demo', help='output folder (default runs/demo)')


# The commands in the order ``dialoc --help`` lists them; a new command is a ``cmd_<name>``,
# an ``add_<name>`` and a line here.
COMMANDS: tuple[Callable[[Subparsers], None], ...] = (
    add_synth, add_score, add_baseline, add_show, add_train, add_average, add_pretrain,
    add_room_reader, add_eval, add_report, add_compare, add_tables, add_localize, add_bag,
    add_coop, add_bench, add_soak, add_demo)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``dialoc`` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog='dialoc', description='Dialog-based localization (DiaLoc) tools: the WAY dataset, '
        'the synthetic benchmark, scoring.')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for add in COMMANDS:
        add(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Print a warning of the data layer as one line, others as Python does."""
    from dialoc_ros.data.way import WayWarning

    if issubclass(category, WayWarning):
        print(f'dialoc: warning: {message}', file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dialoc`` console script."""
    warnings.showwarning = _show_warning
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:          # --help, or a usage error argparse has printed
        return e.code if isinstance(e.code, int) else 2
    try:
        return args.func(args)
    except (CliError, FileNotFoundError, ValueError) as e:
        # WayFormatError, CheckpointError and config errors are ValueErrors that name their
        # input; DIALOC_DEBUG=1 shows the traceback instead.
        if os.environ.get('DIALOC_DEBUG'):
            raise
        print(f'dialoc {args.command}: error: {e}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'dialoc {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
