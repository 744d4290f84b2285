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
Reader for the WAY dataset layout (the LED task), real or synthetic.

The layout is the one of the public WAY release::

    way_splits/{split}_data.json           list of episodes
    floorplans/floor_{f}/{scan}_{f}.png    one RGBA map per floor, 1200 x 700
    floorplans/pix2meshDistance.json       {scan: {"<floor>": {"threeMeterRadius": px}}}
    floorplans/allScans_Node2pix.json      {scan: {viewpoint: [[x, y], unused, floor]}}
    geodistance_nodes.json                 {scan: {vp_a: {vp_b: metres}}}
    connectivity/{scan}_connectivity.json  Matterport3D simulator graph

and, written by the synthetic generator only, ``occupancy/`` (the occupancy-style twin of
``floorplans/``) and ``paraphrased/{split}_data.json`` (episodes with ``paraphrasedDialogArray``).

Pixels in the JSON files are [x=col, y=row] with the origin at the top-left; everything returned
here keeps that convention and says so. Tables are read once per dataset object and maps are read
lazily, when first asked for. Malformed input raises :class:`WayFormatError` naming the file, the
episode and the field.

``detailedNavPath`` should hold one list of moves per Observer turn. When an episode's count
differs (a dialog edited or replaced after the walk), reading its split file issues one
:class:`WayWarning` naming the file and the episodes, and the per-turn ground truth is taken as
:meth:`Episode.turn_location` says: turns past the recorded moves are at the final location and
moves past the last turn are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import json
import math
from pathlib import Path
import re
from typing import Any, Iterator
import warnings

import numpy as np

SPLITS = ('train', 'valSeen', 'valUnseen', 'test')
MAP_WIDTH_PX = 1200
MAP_HEIGHT_PX = 700


@dataclass(frozen=True)
class MapStyle:
    """
    One way of drawing a floor: its name, kind and folder under the dataset root.

    ``kind`` is 'floorplan' (an RGBA image, loaded as RGBA; a bag's ``/map_image``) or
    'occupancy' (an L image with the map_server codes of :mod:`dialoc_ros.data.geometry`, loaded
    as L; a bag's ``/map``). ``colour`` says whether the furniture's colours can be read from it.
    """

    name: str
    kind: str
    folder: str
    summary: str
    colour: bool = True


# The one registry of map styles; the synthetic renders of each are in data/synth/styles.py.
MAP_STYLE_TABLE = {s.name: s for s in (
    MapStyle('floorplan', 'floorplan', 'floorplans', 'the WAY-like colour floor plan'),
    MapStyle('occupancy', 'occupancy', 'occupancy', 'clean occupancy: walls, furniture footprints',
             colour=False),
    MapStyle('grey', 'floorplan', 'floorplans_grey', 'the floor plan in grey levels',
             colour=False),
    MapStyle('mono', 'floorplan', 'floorplans_mono', 'the floor plan in black and white',
             colour=False),
    MapStyle('outline', 'floorplan', 'floorplans_outline',
             'outline-only rooms and furniture, no fills, thinner lines'),
    MapStyle('boxes', 'floorplan', 'floorplans_boxes', 'furniture as plain coloured boxes'),
    MapStyle('labelled', 'floorplan', 'floorplans_labelled', 'the floor plan with room names'),
    MapStyle('slam', 'occupancy', 'occupancy_slam',
             'a lidar SLAM map: ray cast from an exploration walk at scan height', colour=False),
)}
MAP_STYLES = tuple(MAP_STYLE_TABLE)
DEFAULT_MAP_STYLES = ('floorplan', 'occupancy')     # what `dialoc synth` writes unless told
MIXED = 'mixed'                   # train.map_style: 'mixed' or 'mixed:STYLE,STYLE,...'
_STYLE_FOLDERS = {s.name: s.folder for s in MAP_STYLE_TABLE.values()}


def map_style_kind(style: str) -> str:
    """Return the kind of ``style`` ('floorplan' or 'occupancy'); ValueError if unknown."""
    if style not in MAP_STYLE_TABLE:
        raise ValueError(f'map style {style!r}: expected one of {", ".join(MAP_STYLES)}')
    return MAP_STYLE_TABLE[style].kind


def parse_map_styles(text: str) -> tuple[str, ...]:
    """Parse a comma-separated list of map styles ('floorplan,slam'); ValueError on a bad one."""
    styles = tuple(s.strip() for s in text.split(',') if s.strip())
    if not styles:
        raise ValueError(f'map styles {text!r}: expected a comma-separated list of '
                         f'{", ".join(MAP_STYLES)}')
    for s in styles:
        map_style_kind(s)
    return tuple(dict.fromkeys(styles))


def style_mix(style: str) -> tuple[str, ...]:
    """
    Return the styles a training ``map_style`` draws from, one per sample.

    A plain style is itself; 'mixed' is floorplan and occupancy; 'mixed:a,b,c' those styles.
    """
    if style == MIXED:
        return DEFAULT_MAP_STYLES
    if style.startswith(MIXED + ':'):
        return parse_map_styles(style[len(MIXED) + 1:])
    map_style_kind(style)
    return (style,)


def map_to_rgb(array: np.ndarray) -> np.ndarray:
    """Turn a map (RGBA floor plan, RGB, or grey occupancy) into RGB uint8 on white."""
    if array.ndim == 2:
        return np.repeat(array[..., None], 3, axis=2)
    if array.shape[2] == 4:
        alpha = array[..., 3:4].astype(np.float32) / 255.0
        rgb = array[..., :3].astype(np.float32) * alpha + 255.0 * (1.0 - alpha)
        return rgb.round().astype(np.uint8)
    return np.ascontiguousarray(array[..., :3])


class WayFormatError(ValueError):
    """A WAY file is missing or does not follow the layout; the message names what and where."""


class WayWarning(UserWarning):
    """Input the reader takes, but that a person should know about; the message names the file."""


def split_of_file(path: Path | str) -> str:
    """Return the split a split file belongs to: its name before the first underscore."""
    return Path(path).name.split('_', 1)[0]


@dataclass(frozen=True)
class Location:
    """A viewpoint of a scan with its pixel on the floor map ([x=col, y=row])."""

    viewpoint: str
    floor: int
    pixel_xy: tuple[float, float]


@dataclass(frozen=True)
class FinalLocation(Location):
    """Where the observer is at the end of the dialog; ``mesh_xy`` is in metres."""

    mesh_xy: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Episode:
    """One WAY dialog. ``final`` and the paths are absent in the test split."""

    episode_id: str
    scan: str
    dialog: tuple[str, ...]
    final: FinalLocation | None
    nav_path: tuple[str, ...]
    detailed_nav_path: tuple[tuple[Location, ...], ...]
    socket_id: str = ''
    paraphrased_dialog: tuple[str, ...] | None = None

    @property
    def turns(self) -> list[tuple[str, str]]:
        """
        Dialog turns as (locator, observer) pairs.

        A dialog that ends on a Locator message (odd length) has that message dropped here: it
        carries no observation. ``dialog`` keeps every message.
        """
        return [(self.dialog[2 * t], self.dialog[2 * t + 1]) for t in range(len(self.dialog) // 2)]

    @property
    def num_turns(self) -> int:
        """Count the complete (locator, observer) turns."""
        return len(self.dialog) // 2

    def turn_location(self, turn: int) -> Location:
        """
        Ground truth after turn ``turn`` (0-based): the last move of that observer turn.

        A turn without moves leaves the observer where the last move before it ended; turns
        past the recorded path, or with no move recorded before them, give the final location.
        Moves recorded past the last turn are not used (see :attr:`path_turns_differ`).
        """
        if self.final is None:
            raise ValueError(f'episode {self.episode_id} has no ground truth (test split?)')
        if turn >= len(self.detailed_nav_path):
            return self.final
        for steps in reversed(self.detailed_nav_path[:turn + 1]):
            if steps:
                return steps[-1]
        return self.final

    @property
    def path_turns_differ(self) -> bool:
        """Tell whether detailedNavPath has another number of entries than Observer turns."""
        return self.final is not None and len(self.detailed_nav_path) != self.num_turns

    def turn_texts(self, paraphrased: bool = False) -> list[str]:
        """Return each turn as one 'Locator: ... / Observer: ...' string (the node's form)."""
        use_paraphrase = paraphrased and self.paraphrased_dialog
        messages = self.paraphrased_dialog if use_paraphrase else self.dialog
        return [f'Locator: {messages[2 * t]}\nObserver: {messages[2 * t + 1]}'
                for t in range(len(messages) // 2)]


@dataclass(frozen=True)
class ScanNodes:
    """
    The navigation-graph nodes of a scan as arrays, for snapping and scoring.

    ``viewpoints[i]`` sits at ``pixels_xy[i]`` ([x=col, y=row]) on floor ``floors[i]``;
    ``geodesic_m[i, j]`` is the distance along the graph in metres (inf where unknown).
    Only nodes that appear in ``geodistance_nodes.json`` are kept, as the scoring requires.
    """

    scan: str
    viewpoints: tuple[str, ...]
    pixels_xy: np.ndarray
    floors: np.ndarray
    geodesic_m: np.ndarray

    @functools.cached_property
    def index(self) -> dict[str, int]:
        """Viewpoint id to row in the arrays."""
        return {vp: i for i, vp in enumerate(self.viewpoints)}

    def on_floor(self, floor: int) -> np.ndarray:
        """Return the indices of the nodes on ``floor``."""
        return np.flatnonzero(self.floors == floor)


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise WayFormatError(f'{path}: file not found')
    try:
        with path.open('rb') as f:
            return json.load(f)
    except json.JSONDecodeError as e:
        raise WayFormatError(f'{path}: malformed JSON at line {e.lineno} column {e.colno}: '
                             f'{e.msg}') from None
    except UnicodeDecodeError as e:
        raise WayFormatError(f'{path}: not UTF-8 text ({e.reason})') from None


class _Field:
    """Typed access to the fields of one JSON object, with errors that say where."""

    def __init__(self, obj: Any, where: str):
        if not isinstance(obj, dict):
            raise WayFormatError(f'{where}: expected an object, got {type(obj).__name__}')
        self.obj = obj
        self.where = where

    def get(self, key: str, kind: type | tuple[type, ...], required: bool = True) -> Any:
        if key not in self.obj:
            if required:
                raise WayFormatError(f'{self.where}: field {key!r} is missing')
            return None
        value = self.obj[key]
        if not isinstance(value, kind) or isinstance(value, bool):
            names = kind.__name__ if isinstance(kind, type) else '/'.join(k.__name__ for k in kind)
            raise WayFormatError(f'{self.where}: field {key!r} should be {names}, '
                                 f'got {type(value).__name__}')
        return value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value)


def _pixel(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) < 2 or \
            not all(_is_number(v) for v in value[:2]):
        raise WayFormatError(f'{where}: expected a pixel [x, y] of finite numbers, '
                             f'got {value!r}')
    return float(value[0]), float(value[1])


def _floor(value: Any, where: str) -> int:
    # Floors are whole numbers, stored as ints in episodes and as strings in table keys.
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, str) and re.fullmatch(r'-?[0-9]+', value):
        return int(value)
    raise WayFormatError(f'{where}: expected a floor number, got {value!r}')


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise WayFormatError(f'{where}: expected a list of strings')
    return tuple(value)


def parse_episode(obj: Any, where: str) -> Episode:
    """Build an :class:`Episode` from one JSON record; ``where`` prefixes error messages."""
    head = _Field(obj, where)
    episode_id = head.get('episodeId', (str, int))
    where = f'{where} (episode {episode_id})'
    fields = _Field(obj, where)
    scan = fields.get('scanName', str)
    if not scan.strip():
        raise WayFormatError(f"{where}: field 'scanName' is empty")
    dialog = _strings(fields.get('dialogArray', list), f"{where}: field 'dialogArray'")
    if len(dialog) < 2:
        raise WayFormatError(f"{where}: field 'dialogArray' needs at least one Locator and one "
                             f'Observer message, got {len(dialog)}')
    paraphrased = fields.get('paraphrasedDialogArray', list, required=False)
    if paraphrased is not None:
        paraphrased = _strings(paraphrased, f"{where}: field 'paraphrasedDialogArray'")

    final = None
    raw_final = fields.get('finalLocation', dict, required=False)
    if raw_final is not None:
        f = _Field(raw_final, f'{where}: finalLocation')
        mesh = f.get('mesh_coord', list, required=False)
        final = FinalLocation(
            viewpoint=f.get('viewPoint', str),
            floor=_floor(f.get('floor', (int, str)), f'{where}: finalLocation.floor'),
            pixel_xy=_pixel(f.get('pixel_coord', list), f'{where}: finalLocation.pixel_coord'),
            mesh_xy=_pixel(mesh, f'{where}: finalLocation.mesh_coord') if mesh else (0.0, 0.0))

    nav_path = fields.get('navPath', list, required=False)
    nav_path = _strings(nav_path, f"{where}: field 'navPath'") if nav_path is not None else ()
    detailed = []
    for t, turn in enumerate(fields.get('detailedNavPath', list, required=False) or []):
        at = f'{where}: detailedNavPath[{t}]'
        if not isinstance(turn, list):
            raise WayFormatError(f'{at}: expected a list of [viewpoint, [x, y], floor]')
        steps = []
        for s, step in enumerate(turn):
            if not isinstance(step, list) or len(step) < 3 or not isinstance(step[0], str):
                raise WayFormatError(f'{at}[{s}]: expected [viewpoint, [x, y], floor], '
                                     f'got {step!r}')
            steps.append(Location(step[0], _floor(step[2], f'{at}[{s}] floor'),
                                  _pixel(step[1], f'{at}[{s}] pixel')))
        detailed.append(tuple(steps))
    return Episode(episode_id=str(episode_id), scan=scan, dialog=dialog, final=final,
                   nav_path=nav_path, detailed_nav_path=tuple(detailed),
                   socket_id=str(obj.get('socketId', '')), paraphrased_dialog=paraphrased)


def read_episodes(path: Path | str) -> list[Episode]:
    """Read one split file (any ``*_data.json``, e.g. ``train_expanded_data.json``)."""
    path = Path(path)
    records = _read_json(path)
    if not isinstance(records, list):
        raise WayFormatError(f'{path}: expected a JSON list of episodes, '
                             f'got {type(records).__name__}')
    episodes = [parse_episode(r, f'{path}: [{i}]') for i, r in enumerate(records)]
    seen: set[str] = set()
    for e in episodes:
        if e.episode_id in seen:
            raise WayFormatError(f'{path}: episode {e.episode_id}: episodeId is not unique')
        seen.add(e.episode_id)
    differ = [e for e in episodes if e.path_turns_differ]
    if differ:
        first = ', '.join(f'{e.episode_id} ({len(e.detailed_nav_path)} for {e.num_turns})'
                          for e in differ[:3])
        warnings.warn(f'{path}: {len(differ)} of {len(episodes)} episodes have a '
                      'detailedNavPath entry count other than their Observer turns (first: '
                      f'{first}); turns past the recorded moves are scored at the final '
                      'location, moves past the last turn are ignored', WayWarning, stacklevel=2)
    return episodes


class WayDataset:
    """A dataset root in the WAY layout. Tables load on first use, maps on request."""

    def __init__(self, root: Path | str):
        self.root = Path(root)
        if not self.root.is_dir():
            raise WayFormatError(f'{self.root}: dataset root not found')
        self._scan_nodes: dict[str, ScanNodes] = {}

    # -- splits ---------------------------------------------------------------------------

    def split_files(self) -> dict[str, list[Path]]:
        """Split name to its files under ``way_splits/`` (train also has train_expanded)."""
        files: dict[str, list[Path]] = {}
        for path in sorted((self.root / 'way_splits').glob('*_data.json')):
            files.setdefault(split_of_file(path), []).append(path)
        return files

    def episodes(self, split: str, expanded: bool = False,
                 paraphrased: bool = False) -> list[Episode]:
        """
        Episodes of ``split``; ``expanded`` reads ``train_expanded_data.json`` instead.

        ``paraphrased`` reads ``paraphrased/{split}_data.json``, the same episodes with a
        ``paraphrasedDialogArray`` each.
        """
        name = f'{split}_expanded_data.json' if expanded else f'{split}_data.json'
        folder = self.root / ('paraphrased' if paraphrased else 'way_splits')
        path = folder / name
        if not path.is_file():
            available = sorted(self.split_files())
            raise WayFormatError(f'{path}: split file not found (splits here: '
                                 f'{", ".join(available) or "none"})')
        return read_episodes(path)

    # -- per-scan tables ------------------------------------------------------------------

    def _table(self, relative: str) -> dict[str, Any]:
        """Read a JSON table keyed by scan, e.g. ``floorplans/pix2meshDistance.json``."""
        path = self.root / relative
        table = _read_json(path)
        if not isinstance(table, dict):
            raise WayFormatError(f'{path}: expected an object keyed by scan')
        return table

    @functools.cached_property
    def _pix2mesh(self) -> dict[str, dict[str, Any]]:
        return self._table('floorplans/pix2meshDistance.json')

    @functools.cached_property
    def _node2pix(self) -> dict[str, dict[str, Any]]:
        return self._table('floorplans/allScans_Node2pix.json')

    @functools.cached_property
    def _geodistance(self) -> dict[str, dict[str, dict[str, float]]]:
        return self._table('geodistance_nodes.json')

    @property
    def scans(self) -> list[str]:
        """List the scans that have floors in ``pix2meshDistance.json``."""
        return sorted(self._pix2mesh)

    def floors(self, scan: str) -> list[int]:
        """Floor numbers of ``scan`` (the keys of pix2meshDistance, stored as strings)."""
        where = self.root / 'floorplans' / 'pix2meshDistance.json'
        if scan not in self._pix2mesh:
            raise WayFormatError(f'{where}: scan {scan!r} not found')
        if not isinstance(self._pix2mesh[scan], dict):
            raise WayFormatError(f'{where}: scan {scan}: expected an object keyed by floor')
        return sorted(_floor(k, f'{where}: scan {scan}: floor key') for k in self._pix2mesh[scan])

    def px_per_m(self, scan: str, floor: int) -> float:
        """Map pixels per metre on ``floor`` of ``scan``: threeMeterRadius / 3."""
        where = self.root / 'floorplans' / 'pix2meshDistance.json'
        floors = self._pix2mesh.get(scan)
        if floors is None:
            raise WayFormatError(f'{where}: scan {scan!r} not found')
        if not isinstance(floors, dict):
            raise WayFormatError(f'{where}: scan {scan}: expected an object keyed by floor')
        entry = floors.get(str(floor), floors.get(floor))  # type: ignore[call-overload]
        if entry is None:
            raise WayFormatError(f'{where}: scan {scan}: floor {floor} not found')
        radius = _Field(entry, f'{where}: scan {scan} floor {floor}').get(
            'threeMeterRadius', (int, float))
        if radius <= 0:
            raise WayFormatError(f'{where}: scan {scan} floor {floor}: threeMeterRadius must '
                                 f'be positive, got {radius}')
        return float(radius) / 3.0

    def node_pixels(self, scan: str) -> dict[str, Location]:
        """Every node of ``scan`` with its pixel ([x=col, y=row]) and floor."""
        where = self.root / 'floorplans' / 'allScans_Node2pix.json'
        nodes = self._node2pix.get(scan)
        if not isinstance(nodes, dict):
            raise WayFormatError(f'{where}: scan {scan!r} not found')
        out = {}
        for vp, entry in nodes.items():
            at = f'{where}: scan {scan} node {vp}'
            if not isinstance(entry, list) or len(entry) < 3:
                raise WayFormatError(f'{at}: expected [[x, y], unused, floor], got {entry!r}')
            out[vp] = Location(vp, _floor(entry[2], f'{at} floor'), _pixel(entry[0], at))
        return out

    def geodesic(self, scan: str) -> dict[str, dict[str, float]]:
        """Return the raw geodesic table of ``scan``: metres along the navigation graph."""
        table = self._geodistance.get(scan)
        if not isinstance(table, dict):
            raise WayFormatError(f'{self.root / "geodistance_nodes.json"}: scan {scan!r} '
                                 'not found')
        return table

    def scan_nodes(self, scan: str) -> ScanNodes:
        """Nodes of ``scan`` as arrays; only those present in the geodesic table are kept."""
        if scan not in self._scan_nodes:
            self._scan_nodes[scan] = self._build_scan_nodes(scan)
        return self._scan_nodes[scan]

    def _build_scan_nodes(self, scan: str) -> ScanNodes:
        pixels = self.node_pixels(scan)
        table = self.geodesic(scan)
        where = self.root / 'geodistance_nodes.json'
        viewpoints = tuple(vp for vp in pixels if vp in table)
        if not viewpoints:
            raise WayFormatError(f'{where}: scan {scan}: no node of allScans_Node2pix.json has '
                                 'geodesic distances')
        index = {vp: i for i, vp in enumerate(viewpoints)}
        geo = np.full((len(viewpoints), len(viewpoints)), np.inf)
        for vp, i in index.items():
            row = table[vp]
            if not isinstance(row, dict):
                raise WayFormatError(f'{where}: scan {scan} node {vp}: expected an object')
            geo[i, i] = 0.0
            for other, dist in row.items():
                j = index.get(other)
                if j is not None:
                    if not isinstance(dist, (int, float)) or isinstance(dist, bool):
                        raise WayFormatError(f'{where}: scan {scan} {vp}->{other}: distance '
                                             f'should be a number, got {dist!r}')
                    geo[i, j] = float(dist)
        return ScanNodes(scan=scan, viewpoints=viewpoints,
                         pixels_xy=np.array([pixels[vp].pixel_xy for vp in viewpoints]),
                         floors=np.array([pixels[vp].floor for vp in viewpoints]),
                         geodesic_m=geo)

    def connectivity(self, scan: str) -> list[dict[str, Any]]:
        """Read the Matterport3D simulator graph of ``scan``, checking its required fields."""
        path = self.root / 'connectivity' / f'{scan}_connectivity.json'
        graph = _read_json(path)
        if not isinstance(graph, list):
            raise WayFormatError(f'{path}: expected a list of nodes')
        for i, node in enumerate(graph):
            f = _Field(node, f'{path}: [{i}]')
            f.get('image_id', str)
            pose = f.get('pose', list)
            if len(pose) != 16 or not all(_is_number(v) for v in pose):
                raise WayFormatError(f'{path}: [{i}]: pose should be 16 finite numbers '
                                     f'(row-major 4x4), got {len(pose)} values')
            for key in ('visible', 'unobstructed'):
                if len(f.get(key, list)) != len(graph):
                    raise WayFormatError(f'{path}: [{i}]: {key} should have one entry per node '
                                         f'({len(graph)})')
        return graph

    # -- maps -----------------------------------------------------------------------------

    def map_path(self, scan: str, floor: int, style: str = 'floorplan') -> Path:
        """Path of the map image of ``scan`` at ``floor`` in ``style`` (see MAP_STYLE_TABLE)."""
        if style not in _STYLE_FOLDERS:
            raise ValueError(f'map style {style!r}: expected one of {", ".join(MAP_STYLES)}')
        return self.root / _STYLE_FOLDERS[style] / f'floor_{floor}' / f'{scan}_{floor}.png'

    def load_map(self, scan: str, floor: int, style: str = 'floorplan') -> np.ndarray:
        """
        Load a map as an array [row, col, channel]: RGBA uint8 for floor plans, L occupancy.

        Floor plans are returned as RGBA whatever their stored mode.
        """
        from PIL import Image, UnidentifiedImageError

        path = self.map_path(scan, floor, style)
        if not path.is_file():
            raise WayFormatError(f'{path}: map not found for scan {scan} floor {floor}')
        try:
            with Image.open(path) as image:
                image = image.convert('RGBA' if map_style_kind(style) == 'floorplan' else 'L')
                return np.array(image)  # a writable copy, for augmentation in place
        except (UnidentifiedImageError, OSError) as e:
            raise WayFormatError(f'{path}: not a readable image ({e})') from None

    def iter_maps(self, style: str = 'floorplan') -> Iterator[tuple[str, int, Path]]:
        """Every (scan, floor, path) whose map exists in ``style``."""
        for scan in self.scans:
            for floor in self.floors(scan):
                path = self.map_path(scan, floor, style)
                if path.is_file():
                    yield scan, floor, path
