"""
The ``dialoc`` command: dataset tools, scoring and the main job.

Each subcommand is a function ``cmd_<name>(args) -> int``; heavy imports happen inside them so
that ``dialoc --help`` stays fast.
"""

from __future__ import annotations

import argparse
from dataclasses import fields, replace
import os
from pathlib import Path
import sys
from typing import Callable, Sequence

from dialoc_ros.data.scoring import DECODERS
from dialoc_ros.data.way import SPLITS

# The demo bags live beside the package in a checkout (bags/), else in the working folder.
DEFAULT_BAGS = Path(__file__).resolve().parents[1] / 'bags' \
    if (Path(__file__).resolve().parents[1] / 'bags').is_dir() else Path('bags')


class CliError(Exception):
    """A user-facing error: printed without a traceback, exit status 2."""


def cmd_synth(args: argparse.Namespace) -> int:
    """Generate the synthetic WAY benchmark."""
    from dialoc_ros.data.synth.generate import PRESETS, format_summary, generate

    config = PRESETS[args.preset]
    overrides = {f.name: getattr(args, f.name) for f in fields(config)
                 if getattr(args, f.name, None) is not None}
    try:
        config = replace(config, **overrides)
    except ValueError as e:
        raise CliError(str(e)) from None
    out = Path(args.out)
    if out.exists() and any(out.iterdir()) and not args.force:
        raise CliError(f'{out}: output folder is not empty (use --force to write over it)')
    summary = generate(out, seed=args.seed, config=config, progress=not args.quiet)
    print(format_summary(summary))
    return 0


def _episodes(dataset, split: str):
    if split not in SPLITS:
        raise CliError(f'split {split!r}: expected one of {", ".join(SPLITS)}')
    return dataset.episodes(split)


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
    """Predict with a chance baseline, write predictions.json and metrics.json, print the table."""
    from dialoc_ros.data.baselines import baseline_predictions
    from dialoc_ros.data.scoring import (
        format_metrics, score_predictions, write_metrics, write_predictions)
    from dialoc_ros.data.way import WayDataset

    dataset = WayDataset(data)
    episodes = _episodes(dataset, split)
    predictions = baseline_predictions(dataset, episodes, name, seed=seed)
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
    """Chance-level baselines."""
    run_baseline(args.data, args.split, args.name, args.out, args.seed)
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
    episode_figure(dataset, episode).save(out)
    print(f'wrote {out} (episode {episode.episode_id}, scan {episode.scan})')
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Train DiaLoc or a LingUNet baseline from a preset, with overrides."""
    from dialoc_ros.model.config import override, preset
    from dialoc_ros.model.train import train

    try:
        config = override(preset(args.preset), args.overrides)
    except ValueError as e:
        raise CliError(str(e)) from None
    summary = train(config, args.data, args.out, resume=args.resume, device=args.device,
                    cache_dir=args.cache, progress=not args.quiet)
    print(f'trained {summary["epochs"]} epochs ({summary["steps"]} steps) in '
          f'{summary["seconds"]} s; best checkpoint {Path(args.out) / "best.pt"}')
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
        summary = pretrain(model, config, args.out, progress=not args.quiet)
    except ValueError as e:
        raise CliError(str(e)) from None
    print(f'pre-trained on {summary["maps"]} maps in {summary["seconds"]} s; held out: '
          f'{summary["final"]["held_out"]}; weights {summary["weights"]} '
          f'(dialoc train --set model.vit_weights={summary["weights"]})')
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    """Evaluate a checkpoint: predictions, metrics, figures."""
    from dialoc_ros.data.way import WayDataset
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.evaluate import evaluate
    from dialoc_ros.model.train import pick_device

    _episodes(WayDataset(args.data), args.split)       # a bad root or split fails first
    device = str(pick_device(args.device))
    model, config, _ = checkpoint.load(args.checkpoint, device=device)
    evaluate(model, config, args.data, args.split, args.out, mode=args.mode,
             style=args.map_style, device=device, limit=args.limit, cache_dir=Path(args.cache),
             progress=not args.quiet, decode=args.decode)
    print(f'wrote {args.out}/predictions.json, metrics.json and figures')
    return 0


def cmd_tables(args: argparse.Namespace) -> int:
    """Make the paper's comparison and ablation tables from trained runs."""
    from dialoc_ros.model.tables import make_tables

    print(make_tables([Path(r) for r in args.runs], Path(args.data), Path(args.out),
                      device=args.device, progress=not args.quiet, decode=args.decode))
    print(f'wrote {Path(args.out) / "tables.md"}')
    return 0


def cmd_localize(args: argparse.Namespace) -> int:
    """Localize from a dialog typed at the terminal, one turn per line, on a map file."""
    from dialoc_ros.localizer.terminal import localize

    applied = localize(Path(args.map), sys.stdin, Path(args.out), checkpoint=args.checkpoint,
                       resolution_m=args.resolution,
                       waypoints=Path(args.waypoints) if args.waypoints else None,
                       top_k=args.top_k, device=args.device)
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
                   ceiling=ceiling, questions=args.questions or (), progress=not args.quiet)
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
                     progress=not args.quiet, images=args.images)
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
    payload = replay(bags, args.out, checkpoint=args.checkpoint, progress=not args.quiet)
    print(format_summary(payload['summary']))
    for episode_id, e in payload['episodes'].items():
        les = ' '.join(f'{t["geodesic_le_m"]:.1f}' for t in e['turns'])
        print(f'  episode {episode_id} ({e["scan"]}): LE per turn (m) {les}')
    print(f'wrote {Path(args.out) / "results.json"}, output bags and overlay strips')
    for error in payload['errors'].values():
        print(f'dialoc demo: error: {error}', file=sys.stderr)
    return 1 if payload['errors'] else 0


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``dialoc train`` (also used by ``python -m ...model.train``)."""
    parser.add_argument('--preset', default='tiny-cpu', help='tiny-cpu, paper or test')
    parser.add_argument('--data', required=True, help='dataset root (WAY layout)')
    parser.add_argument('--out', required=True, help='run folder')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='SECTION.NAME=VALUE',
                        help='override a setting, e.g. --set train.epochs=3 --set model.mode=i '
                        '(repeatable)')
    parser.add_argument('--resume', action='store_true', help='continue from RUN/last.pt')
    parser.add_argument('--device', default='auto', help='auto, cpu or cuda')
    parser.add_argument('--cache', default='cache', help='folder for cached text features')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')


def _flag(text: str) -> bool:
    """Read a yes/no option value as ``--set`` does (``config.parse_flag``)."""
    from dialoc_ros.model.config import parse_flag

    try:
        return parse_flag(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``dialoc`` and its subcommands."""
    from dialoc_ros.data.synth.generate import PRESETS, SynthConfig
    from dialoc_ros.model.config import PretrainConfig

    parser = argparse.ArgumentParser(
        prog='dialoc', description='Dialog-based localization (DiaLoc) tools: the WAY dataset, '
        'the synthetic benchmark, scoring.')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    def add(name: str, func: Callable[[argparse.Namespace], int], help_: str
            ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=func.__doc__)
        p.set_defaults(func=func)
        return p

    p = add('synth', cmd_synth, 'generate a synthetic benchmark in the WAY layout')
    p.add_argument('--out', required=True, help='dataset root to write')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--preset', choices=sorted(PRESETS), default='default',
                   help='size preset (default: WAY-sized; tiny is for tests)')
    for f in fields(SynthConfig):
        p.add_argument(f'--{f.name.replace("_", "-")}', dest=f.name,
                       type=float if f.type in (float, 'float') else int,
                       help=f'override the preset (default preset: {f.default})')
    p.add_argument('--force', action='store_true', help='write into a non-empty folder')
    p.add_argument('--quiet', action='store_true', help='no progress bars')

    p = add('score', cmd_score, 'score predictions (LE, Acc@k, CMC, per turn)')
    p.add_argument('--data', required=True, help='dataset root (WAY layout)')
    p.add_argument('--split', required=True, help='train, valSeen, valUnseen or test')
    p.add_argument('--predictions', required=True,
                   help='{episodeId: {"viewpoint": vp, "turns": [...]}} JSON file')
    p.add_argument('--out', required=True, help='folder for metrics.json')

    p = add('baseline', cmd_baseline, 'chance-level baselines (random or map-centre node)')
    p.add_argument('name', choices=('random', 'center'))
    p.add_argument('--data', required=True, help='dataset root (WAY layout)')
    p.add_argument('--split', required=True, help='train, valSeen, valUnseen or test')
    p.add_argument('--out', required=True, help='folder for predictions.json and metrics.json')
    p.add_argument('--seed', type=int, default=0, help='seed of the random baseline')

    p = add('show', cmd_show, 'draw an episode (floor plan, occupancy map, path, dialog)')
    p.add_argument('--data', required=True, help='dataset root (WAY layout)')
    p.add_argument('--split', default='valUnseen', help='split (default valUnseen)')
    p.add_argument('--episode', help='episodeId (default: the first of the split)')
    p.add_argument('--out', required=True, help='PNG file to write')

    p = add('train', cmd_train, 'train DiaLoc-e/-i, single-shot DiaLoc or LingUNet(-e/-i)')
    add_train_arguments(p)

    p = add('pretrain', cmd_pretrain, "pre-train DiaLoc's ViT on maps of new synthetic buildings")
    p.add_argument('--preset', default='tiny-cpu', help='model preset whose ViT to pre-train')
    p.add_argument('--set', dest='overrides', action='append', default=[],
                   metavar='model.NAME=VALUE', help='override a model setting (repeatable)')
    p.add_argument('--out', required=True, help='folder for vit.pt, log.jsonl, summary.json')
    for f in fields(PretrainConfig):
        p.add_argument(f'--{f.name.replace("_", "-")}', dest=f.name,
                       type=_flag if f.type in (bool, 'bool') else
                       float if f.type in (float, 'float') else int,
                       help="(default: the preset's train.bf16)" if f.name == 'bf16'
                       else f'(default {f.default})')
    p.add_argument('--quiet', action='store_true', help='no progress bars')

    p = add('eval', cmd_eval, 'evaluate a checkpoint (predictions, metrics, figures)')
    p.add_argument('--checkpoint', default='default',
                   help='checkpoint file, or "default" for the bundled one')
    p.add_argument('--data', required=True, help='dataset root (WAY layout)')
    p.add_argument('--split', required=True, help='train, valSeen or valUnseen')
    p.add_argument('--out', required=True, help='output folder')
    p.add_argument('--mode', choices=('multi', 'single'), default='multi',
                   help='multi: a prediction after every turn; single: one from the dialog')
    p.add_argument('--map-style', choices=('floorplan', 'occupancy'), default='floorplan',
                   help='which render of the maps to use')
    p.add_argument('--decode', choices=DECODERS, default='argmax',
                   help="belief to waypoint: argmax (the paper's, default), acc5 (most belief "
                        'within 5 m) or le (least expected error)')
    p.add_argument('--limit', type=int, default=0, help='only the first N episodes')
    p.add_argument('--device', default='auto', help='auto, cpu or cuda')
    p.add_argument('--cache', default='cache', help='folder for cached text features')
    p.add_argument('--quiet', action='store_true', help='no progress bars')

    p = add('tables', cmd_tables, "the paper's comparison and ablation tables from runs")
    p.add_argument('--runs', nargs='+', required=True, help='run folders (with best.pt)')
    p.add_argument('--data', required=True, help='dataset root (WAY layout)')
    p.add_argument('--out', required=True, help='folder for tables.md')
    p.add_argument('--decode', choices=DECODERS, default='argmax',
                   help='belief to waypoint, as in dialoc eval (default: argmax)')
    p.add_argument('--device', default='cpu', help='cpu or cuda')
    p.add_argument('--quiet', action='store_true', help='no progress bars')

    p = add('localize', cmd_localize, 'localize on a map from turns typed on stdin (no ROS)')
    p.add_argument('--map', required=True,
                   help='map_server YAML, WAY floor plan PNG, or an image with --resolution')
    p.add_argument('--resolution', type=float, help='metres per pixel of an image map')
    p.add_argument('--waypoints', help='JSON list of [x, y] or lines "x,y" (map frame, m)')
    p.add_argument('--checkpoint', default='default', help='checkpoint, or "default"')
    p.add_argument('--top-k', type=int, default=3, help='hypotheses to print (default 3)')
    p.add_argument('--out', default='runs/localize', help='folder for the overlay PNGs')
    p.add_argument('--device', default='cpu', help='cpu or cuda')

    p = add('coop', cmd_coop, 'cooperative localization: the locator chooses the next question')
    p.add_argument('--data', required=True, help='synthetic benchmark root (dialoc synth)')
    p.add_argument('--split', default='valUnseen', help='split (default valUnseen)')
    p.add_argument('--turns', type=int, default=3, help='turns per episode (default 3)')
    p.add_argument('--policy', nargs='+', choices=('chosen', 'dataset', 'random'),
                   default=['chosen', 'dataset', 'random'], help='policies (default: all)')
    p.add_argument('--out', required=True, help='folder for metrics, predictions, figure')
    p.add_argument('--checkpoint', default='default', help='checkpoint, or "default"')
    p.add_argument('--limit', type=int, default=0, help='only the first N episodes')
    p.add_argument('--decode', choices=DECODERS, default='argmax',
                   help='belief to waypoint, as in dialoc eval (default: argmax)')
    p.add_argument('--criterion', choices=('entropy', 'acc5'), default='entropy',
                   help='expected entropy drop (default) or expected mass within 5 m')
    p.add_argument('--prior', choices=('frequency', 'em', 'flat'), default='frequency',
                   help="answer prior of the chooser's answer model (default frequency)")
    p.add_argument('--temperature', default='0.5',
                   help='power of the evidence maps in the answer model (default 0.5), or a '
                   'JSON file of them per question kind (scripts/coop_answer_fit.py)')
    p.add_argument('--seed', type=int, default=0, help="the observer's and random's seed")
    p.add_argument('--ceiling', help='metrics.json whose per-turn Acc@5 is drawn as the ceiling')
    p.add_argument('--questions', nargs='+', metavar='QID',
                   help='only these bank questions for chosen and random (default: all)')
    p.add_argument('--threads', type=int, default=0, help='torch threads (0: its default)')
    p.add_argument('--device', default='cpu', help='cpu or cuda')
    p.add_argument('--quiet', action='store_true', help='no progress bar')

    bag = sub.add_parser('bag', help='MCAP dialog bags: convert WAY episodes, replay them',
                         description='MCAP rosbag2 bags of WAY episodes.')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True, metavar='BAGCOMMAND')
    p = bag_sub.add_parser('convert', help='one bag per WAY episode',
                           description=cmd_bag_convert.__doc__)
    p.set_defaults(func=cmd_bag_convert)
    p.add_argument('--data', required=True, help='dataset root (WAY layout)')
    p.add_argument('--split', required=True, help='train, valSeen or valUnseen')
    p.add_argument('--out', required=True, help='folder for the bags')
    p.add_argument('--limit', type=int, default=0, help='only the first N episodes')
    p.add_argument('--episodes', nargs='+', metavar='ID', help='only these episodeIds')
    p.add_argument('--map-style', choices=('floorplan', 'occupancy', 'both'), default='both',
                   help='record /map_image, /map or both (default both)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p = bag_sub.add_parser('replay', help='play bags into the localizer node, score it',
                           description=cmd_bag_replay.__doc__)
    p.set_defaults(func=cmd_bag_replay)
    p.add_argument('bags', nargs='+', help='episode bag folders')
    p.add_argument('--out', help='folder for results, output bags, strips (lock-step)')
    p.add_argument('--checkpoint', default='default', help='checkpoint, or "default"')
    p.add_argument('--map-source', choices=('image', 'grid'), default='image',
                   help='map the node uses when a bag has both (default image)')
    p.add_argument('--images', action='store_true',
                   help='also record the full-resolution heatmap and overlay images (slower)')
    p.add_argument('--realtime', action='store_true',
                   help="publish onto the live ROS graph with the bag's timing and /clock "
                   '(for a running robot stack) instead of the in-process lock-step replay')
    p.add_argument('--rate', type=float, default=1.0, help='speed factor with --realtime')
    p.add_argument('--quiet', action='store_true', help='no progress bar')

    p = add('bench', cmd_bench, 'per-turn cost against recomputation, node latency, memory')
    p.add_argument('--checkpoint', default='default', help='checkpoint, or "default"')
    p.add_argument('--data', help='dataset root for the evaluation throughput (optional)')
    p.add_argument('--node-turns', type=int, default=200, help='turns through the node')
    p.add_argument('--map', help='time the node on this map_server YAML (default: a synthetic '
                   '600 x 400 grid)')
    p.add_argument('--repeats', type=int, default=5, help='repeats per timing')
    p.add_argument('--json', help='write the figures to this JSON file')

    p = add('soak', cmd_soak, 'endurance: one node process serves many episodes back to back')
    p.add_argument('--episodes', type=int, default=300, help='episodes to play (default 300)')
    p.add_argument('--data', help='dataset root (WAY layout); default: a small synthetic '
                   'benchmark generated for the run')
    p.add_argument('--checkpoint', default='default', help='checkpoint, or "default"')
    p.add_argument('--warmup', type=int, default=20,
                   help='episodes before the reference memory sample (default 20)')
    p.add_argument('--domain-id', type=int, default=71, help='ROS domain of the run')
    p.add_argument('--json', help='write the result to this JSON file')
    p.add_argument('--quiet', action='store_true', help='no progress bar')

    p = add('demo', cmd_demo, 'the main job: the bundled checkpoint replays the bundled bags')
    p.add_argument('--bags', default=str(DEFAULT_BAGS),
                   help=f'folder of episode bags (default {DEFAULT_BAGS})')
    p.add_argument('--checkpoint', default='default', help='checkpoint, or "default"')
    p.add_argument('--out', default='runs/demo', help='output folder (default runs/demo)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dialoc`` console script."""
    args = build_parser().parse_args(argv)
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
