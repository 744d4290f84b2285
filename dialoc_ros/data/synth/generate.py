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
Write a complete synthetic benchmark in the WAY layout (see dialoc_ros.data.way).

Buildings are split three ways: train buildings (train and valSeen episodes), valUnseen
buildings and test buildings, never shared. Every random draw comes from a generator seeded by
(seed, what, index), so the same seed writes byte-identical files whatever is generated first.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field, fields
import json
from pathlib import Path
import time
from typing import Any, Iterator, Sequence

from dialoc_ros.data.facts import FACTS_DIR, FACTS_FORMAT
from dialoc_ros.data.synth.banks import load_bank, say_turn, TEMPLATE, wording_names
from dialoc_ros.data.synth.buildings import Building, scan_name
from dialoc_ros.data.synth.dialogs import CLOSING, EpisodePlan, plan_episode, Scene, word_plan
from dialoc_ros.data.synth.families import (
    check_families, DEFAULT_FAMILY, family_of, make_family_building)
from dialoc_ros.data.synth.graph import build_graph, FLOOR_HEIGHT_M
from dialoc_ros.data.synth.styles import render_style
from dialoc_ros.data.synth.wrong import choose_wrong, said_plan, WrongFact
from dialoc_ros.data.way import DEFAULT_MAP_STYLES, MAP_HEIGHT_PX, MAP_STYLE_TABLE
import numpy as np
from PIL import Image
from tqdm import tqdm

CAMERA_HEIGHT_M = 1.5
_SPLIT_CODES = {'train': 1, 'valSeen': 2, 'valUnseen': 3, 'test': 4}
_WRONG_STREAM = 40             # (seed, 40 + split code, k): the wrong answers' own draws
_WORDING_STREAM = 50           # (seed, 50 + split code, k): which wording an episode gets


@dataclass
class SynthConfig:
    """How big the benchmark is. The defaults are sized like WAY."""

    train_buildings: int = 60
    val_unseen_buildings: int = 11
    test_buildings: int = 12
    train_episodes: int = 4000
    val_seen_episodes: int = 300
    val_unseen_episodes: int = 500
    test_episodes: int = 500
    two_floor_share: float = 0.4
    # The share of episodes in which one observer answer states one wrong fact (data.synth.wrong);
    # 0 writes the clean benchmark, and a share > 0 the same episodes with those answers changed.
    wrong_answer_share: float = 0.0
    # The building families (data.synth.families), in turn within each split; the default
    # writes the benchmark as before families existed.
    families: tuple[str, ...] = (DEFAULT_FAMILY,)
    # The wordings (data.synth.banks: 'template', the generator's own, and phrase banks), one
    # per episode drawn from its own stream, and the share of turns said in a way of speaking
    # (rambling, terse, typos, another order). The defaults word the benchmark as before; the
    # same seed plans the same episodes whatever the wording.
    wording: tuple[str, ...] = (TEMPLATE,)
    speech_share: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == 'families':
                self.families = check_families(value)
            elif f.name == 'wording':
                self.wording = wording_names(','.join(value))
            elif f.name in ('two_floor_share', 'wrong_answer_share', 'speech_share'):
                if not 0.0 <= value <= 1.0:
                    raise ValueError(f'{f.name} must be in [0, 1], got {value}')
            elif value < 1:
                raise ValueError(f'{f.name} must be at least 1, got {value}')


PRESETS = {
    'default': SynthConfig(),
    'small': SynthConfig(train_buildings=12, val_unseen_buildings=4, test_buildings=3,
                         train_episodes=600, val_seen_episodes=60, val_unseen_episodes=100,
                         test_episodes=60),
    'tiny': SynthConfig(train_buildings=3, val_unseen_buildings=2, test_buildings=1,
                        train_episodes=24, val_seen_episodes=8, val_unseen_episodes=12,
                        test_episodes=6, two_floor_share=0.5),
}


@dataclass
class SynthBuilding:
    """A generated building with what is needed to write it and to plan episodes in it."""

    building: Building
    scene: Scene


def _rng(seed: int, *path: int) -> np.random.Generator:
    return np.random.default_rng([seed, *path])


def _pixel(building: Building, xy: tuple[float, float]) -> list[int]:
    return [int(round(xy[0] * building.px_per_m)), int(round(xy[1] * building.px_per_m))]


def _location(sb: SynthBuilding, node: int) -> list:
    n = sb.scene.graph.nodes[node]
    return [n.viewpoint, _pixel(sb.building, n.xy), n.floor]


def make_synth_building(seed: int, index: int, two_floor_share: float,
                        used_names: set[str], family: str = DEFAULT_FAMILY) -> SynthBuilding:
    """Make building number ``index`` of the benchmark with ``seed``, of ``family``."""
    rng = _rng(seed, 0, index)
    name = scan_name(rng)
    while name in used_names:
        name = scan_name(rng)
    used_names.add(name)
    floors = 2 if rng.random() < two_floor_share else 1
    building = make_family_building(rng, name, floors, family)
    return SynthBuilding(building, Scene(building, build_graph(rng, building)))


def episode_record(sb: SynthBuilding, plan: EpisodePlan, dialog: list[str], episode_id: str,
                   socket_id: str, with_ground_truth: bool) -> dict[str, Any]:
    """One episode in the WAY schema."""
    record: dict[str, Any] = {'episodeId': episode_id, 'scanName': sb.building.scan,
                              'dialogArray': dialog}
    if with_ground_truth:
        final = plan.turns[-1].path[-1]
        n = sb.scene.graph.nodes[final]
        x_m, y_m = n.xy
        record['finalLocation'] = {
            'viewPoint': n.viewpoint, 'floor': n.floor, 'pixel_coord': _pixel(sb.building, n.xy),
            'mesh_coord': [round(x_m, 3), round(MAP_HEIGHT_PX / sb.building.px_per_m - y_m, 3)]}
        nav = [plan.start]
        for turn in plan.turns:
            nav += [i for i in turn.path if i != nav[-1]]
        record['navPath'] = [sb.scene.graph.nodes[i].viewpoint for i in nav]
        record['detailedNavPath'] = [[_location(sb, i) for i in turn.path]
                                     for turn in plan.turns]
    record['socketId'] = socket_id
    return record


def scan_facts(sb: SynthBuilding) -> dict[str, Any]:
    """Return the scan's entry of ``facts/scans.json``: viewpoints in node order, their rooms."""
    floors = {f.level: f for f in sb.building.floors}
    out = {'viewpoints': [n.viewpoint for n in sb.scene.graph.nodes],
           'rooms': [[n.floor, n.room, floors[n.floor].rooms[n.room].room_type]
                     for n in sb.scene.graph.nodes]}
    if sb.building.family != DEFAULT_FAMILY:        # (the default: as before families)
        out['family'] = sb.building.family
    return out


def episode_facts(sb: SynthBuilding, plan: EpisodePlan,
                  wrong: WrongFact | None = None) -> dict[str, Any]:
    """
    Return an episode's entry of ``facts/{split}_facts.json``: facts, consistent sets.

    The facts and sets are the truth; the turn with a ``wrong`` fact also names it.
    """
    turns = [{'facts': [[f.kind, *f.values] for f in turn.facts], 'moved': turn.moved,
              'consistent': turn.consistent, 'alone': turn.alone} for turn in plan.turns]
    if wrong is not None:
        turns[wrong.turn]['wrong'] = wrong.as_json()
    return {'scan': sb.building.scan, 'turns': turns}


def _write_json(path: Path, obj: Any, indent: int | None = None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', encoding='utf-8') as f:
        json.dump(obj, f, indent=indent, separators=(',', ':') if indent is None else None)
        f.write('\n')


def _save_png(path: Path, array: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(array).save(path, optimize=False, compress_level=6)


def write_maps(root: Path, sb: SynthBuilding, styles: Sequence[str] = DEFAULT_MAP_STYLES
               ) -> None:
    """Render every floor of ``sb`` in each map style (with a map_server YAML if occupancy)."""
    b = sb.building
    scan = b.scan
    for style in styles:
        folder = root / MAP_STYLE_TABLE[style].folder
        for floor in b.floors:
            f = floor.level
            _save_png(folder / f'floor_{f}' / f'{scan}_{f}.png',
                      render_style(style, b, floor, sb.scene.graph))
            if MAP_STYLE_TABLE[style].kind == 'occupancy':
                (folder / f'floor_{f}' / f'{scan}_{f}.yaml').write_text(
                    f'image: {scan}_{f}.png\nmode: trinary\nresolution: {1.0 / b.px_per_m:.6f}\n'
                    'origin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n'
                    'free_thresh: 0.25\n', encoding='utf-8')


def write_building_files(root: Path, sb: SynthBuilding, tables: dict[str, dict],
                         styles: Sequence[str] = DEFAULT_MAP_STYLES) -> None:
    """Render the map styles and add the scan's entries to the shared tables."""
    write_maps(root, sb, styles)
    b, graph = sb.building, sb.scene.graph
    scan = b.scan
    tables['pix2mesh'][scan] = {str(f.level): {'threeMeterRadius': round(3 * b.px_per_m, 3)}
                                for f in b.floors}
    tables['node2pix'][scan] = {
        n.viewpoint: [_pixel(b, n.xy), round(n.floor * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M, 3),
                      n.floor] for n in graph.nodes}
    vps = [n.viewpoint for n in graph.nodes]
    geo = np.round(graph.geodesic_m, 2)
    tables['geodistance'][scan] = {
        a: {b_: float(geo[i, j]) for j, b_ in enumerate(vps)} for i, a in enumerate(vps)}
    adjacency = np.zeros((len(vps), len(vps)), dtype=bool)
    for i, j in graph.edges:
        adjacency[i, j] = adjacency[j, i] = True
    rooms = [(n.floor, n.room) for n in graph.nodes]
    connectivity = []
    for i, n in enumerate(graph.nodes):
        x_m, y_m = n.xy
        z_m = n.floor * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M
        pose = [1.0, 0.0, 0.0, round(x_m, 4), 0.0, 1.0, 0.0,
                round(MAP_HEIGHT_PX / b.px_per_m - y_m, 4), 0.0, 0.0, 1.0, z_m,
                0.0, 0.0, 0.0, 1.0]
        visible = [bool(adjacency[i, j] or (rooms[i] == rooms[j] and i != j))
                   for j in range(len(vps))]
        connectivity.append({'image_id': n.viewpoint, 'pose': pose, 'included': True,
                             'visible': visible,
                             'unobstructed': [bool(v) for v in adjacency[i]],
                             'height': CAMERA_HEIGHT_M})
    _write_json(root / 'connectivity' / f'{scan}_connectivity.json', connectivity)


@dataclass
class SplitStats:
    """What the summary reports for one split."""

    episodes: int = 0
    turns: Counter = field(default_factory=Counter)
    rooms_after_turn: dict[int, list[int]] = field(default_factory=dict)
    nodes_after_turn: dict[int, list[int]] = field(default_factory=dict)
    moves: int = 0
    wrong_answers: int = 0

    def add(self, plan: EpisodePlan) -> None:
        self.episodes += 1
        self.turns[len(plan.turns)] += 1
        for t, turn in enumerate(plan.turns):
            self.rooms_after_turn.setdefault(t + 1, []).append(turn.candidates)
            self.nodes_after_turn.setdefault(t + 1, []).append(turn.candidate_nodes)
            self.moves += bool(turn.moved)

    def as_dict(self) -> dict[str, Any]:
        return {'episodes': self.episodes,
                'turns_histogram': {str(k): self.turns[k] for k in sorted(self.turns)},
                'mean_rooms_consistent_after_turn': {
                    str(t): round(float(np.mean(v)), 3)
                    for t, v in sorted(self.rooms_after_turn.items())},
                'mean_waypoints_consistent_after_turn': {
                    str(t): round(float(np.mean(v)), 3)
                    for t, v in sorted(self.nodes_after_turn.items())},
                'turns_with_a_move': self.moves,
                **({'episodes_with_a_wrong_answer': self.wrong_answers}
                   if self.wrong_answers else {})}


def synth_buildings(seed: int, config: SynthConfig, progress: bool = False
                    ) -> Iterator[SynthBuilding]:
    """Make the benchmark's buildings in order: train, then valUnseen, then test."""
    n_buildings = config.train_buildings + config.val_unseen_buildings + config.test_buildings
    names: set[str] = set()
    for index in tqdm(range(n_buildings), desc='buildings', unit='bldg', disable=not progress):
        yield make_synth_building(seed, index, config.two_floor_share, names, family_of(
            config.families, index, (config.train_buildings, config.val_unseen_buildings,
                                     config.test_buildings)))


def generate(out: Path | str, seed: int = 0, config: SynthConfig | None = None,
             progress: bool = True,
             map_styles: Sequence[str] = DEFAULT_MAP_STYLES) -> dict[str, Any]:
    """
    Write the benchmark under ``out`` and return its summary (also ``out/summary.json``).

    ``map_styles`` are the renders written (``dialoc_ros.data.way.MAP_STYLE_TABLE``).
    """
    config = config or SynthConfig()
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    tables: dict[str, dict] = {'pix2mesh': {}, 'node2pix': {}, 'geodistance': {}}
    buildings = []
    for sb in synth_buildings(seed, config, progress):
        write_building_files(root, sb, tables, map_styles)
        buildings.append(sb)
    train_b = buildings[:config.train_buildings]
    unseen_b = buildings[config.train_buildings:config.train_buildings +
                         config.val_unseen_buildings]
    test_b = buildings[config.train_buildings + config.val_unseen_buildings:]
    plan_splits = (('train', train_b, config.train_episodes),
                   ('valSeen', train_b, config.val_seen_episodes),
                   ('valUnseen', unseen_b, config.val_unseen_episodes),
                   ('test', test_b, config.test_episodes))
    stats: dict[str, SplitStats] = {}
    next_id = 0
    for split, pool, count in plan_splits:
        records, paraphrased, facts = [], [], {}
        stats[split] = SplitStats()
        for k in tqdm(range(count), desc=f'{split} episodes', unit='ep', disable=not progress):
            rng = _rng(seed, _SPLIT_CODES[split], k)
            sb = pool[k % len(pool)]
            plan = plan_episode(rng, sb.scene)
            wrong = said = None
            if config.wrong_answer_share:
                draw = _rng(seed, _WRONG_STREAM + _SPLIT_CODES[split], k)
                if draw.random() < config.wrong_answer_share:
                    wrong = choose_wrong(draw, sb.scene, plan)
                    said = said_plan(plan, wrong) if wrong is not None else None
                    stats[split].wrong_answers += wrong is not None
            say, closings = _wording(config, _rng(seed, _WORDING_STREAM + _SPLIT_CODES[split], k))
            dialog, registers = word_plan(rng, plan, said=said, say=say, closings=closings)
            para, _ = word_plan(_rng(seed, 10 + _SPLIT_CODES[split], k), plan, registers,
                                said=said, say=say, closings=closings)
            socket_id = rng.bytes(8).hex()
            record = episode_record(sb, plan, dialog, str(next_id), socket_id, split != 'test')
            next_id += 1
            records.append(record)
            facts[record['episodeId']] = episode_facts(sb, plan, wrong)
            paraphrased.append({**record, 'paraphrasedDialogArray': para})
            stats[split].add(plan)
        _write_json(root / 'way_splits' / f'{split}_data.json', records, indent=1)
        _write_json(root / 'paraphrased' / f'{split}_data.json', paraphrased, indent=1)
        _write_json(root / FACTS_DIR / f'{split}_facts.json',
                    {'format': FACTS_FORMAT, 'split': split, 'episodes': facts})
    _write_json(root / 'floorplans' / 'pix2meshDistance.json', tables['pix2mesh'], indent=1)
    _write_json(root / 'floorplans' / 'allScans_Node2pix.json', tables['node2pix'])
    _write_json(root / 'geodistance_nodes.json', tables['geodistance'])
    _write_json(root / FACTS_DIR / 'scans.json',
                {sb.building.scan: scan_facts(sb) for sb in buildings})
    waypoints = [int(np.sum([n.floor == f.level for n in sb.scene.graph.nodes]))
                 for sb in buildings for f in sb.building.floors]
    summary = {
        'seed': seed, 'config': {k: v for k, v in asdict(config).items()
                                 if (k != 'wrong_answer_share' or v) and   # clean: as before
                                 (k != 'families' or v != (DEFAULT_FAMILY,)) and
                                 (k != 'wording' or v != (TEMPLATE,)) and
                                 (k != 'speech_share' or v)},
        'buildings': {'train': [sb.building.scan for sb in train_b],
                      'valUnseen': [sb.building.scan for sb in unseen_b],
                      'test': [sb.building.scan for sb in test_b]},
        'floors': len(waypoints),
        'waypoints_per_floor': {'mean': round(float(np.mean(waypoints)), 2),
                                'min': int(np.min(waypoints)), 'max': int(np.max(waypoints))},
        'splits': {s: st.as_dict() for s, st in stats.items()},
    }
    _write_json(root / 'summary.json', summary, indent=1)
    summary['seconds'] = round(time.perf_counter() - started, 1)
    return summary


def _wording(config: SynthConfig, draw: np.random.Generator):
    """Return (say, closings) for one episode: its wording drawn from ``config.wording``."""
    if config.wording == (TEMPLATE,) and not config.speech_share:
        return None, CLOSING                               # as before banks existed
    name = config.wording[int(draw.integers(len(config.wording)))]
    bank = None if name == TEMPLATE else load_bank(name)

    def say(rng, turn, first, written):
        return say_turn(rng, bank, config.speech_share, turn, first, written)
    return say, CLOSING if bank is None else bank.questions['closing']


def format_summary(summary: dict[str, Any]) -> str:
    """Format the summary as a readable report."""
    lines = [f'synthetic WAY benchmark, seed {summary["seed"]}: {summary["floors"]} floors in '
             f'{sum(len(v) for v in summary["buildings"].values())} buildings '
             f'(train {len(summary["buildings"]["train"])}, valUnseen '
             f'{len(summary["buildings"]["valUnseen"])}, test '
             f'{len(summary["buildings"]["test"])})']
    w = summary['waypoints_per_floor']
    lines.append(f'waypoints per floor: mean {w["mean"]}, min {w["min"]}, max {w["max"]}')
    lines.append(f'{"split":<10}{"episodes":>9}   turns per dialog (1..6)')
    for split, s in summary['splits'].items():
        hist = ' '.join(f'{s["turns_histogram"].get(str(t), 0):>5}' for t in range(1, 7))
        lines.append(f'{split:<10}{s["episodes"]:>9}   {hist}')
    lines.append('mean rooms consistent with the dialog so far, after turn 1, 2, ...:')
    for split, s in summary['splits'].items():
        values = ' '.join(f'{v:6.2f}' for v in s['mean_rooms_consistent_after_turn'].values())
        lines.append(f'  {split:<10}{values}')
    lines.append('mean waypoints consistent with the dialog so far, after turn 1, 2, ...:')
    for split, s in summary['splits'].items():
        values = ' '.join(f'{v:6.1f}' for v in s['mean_waypoints_consistent_after_turn'].values())
        lines.append(f'  {split:<10}{values}')
    if 'seconds' in summary:
        lines.append(f'generated in {summary["seconds"]} s')
    return '\n'.join(lines)
