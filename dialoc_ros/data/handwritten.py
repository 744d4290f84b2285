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
Hand-written test dialogs: episodes whose dialogs a person wrote from the floor plans.

The files live in ``dialoc_ros/data/handwritten/`` (see its README): WAY split files in the
ordinary schema, written for the unseen buildings of one generated benchmark, so they only make
sense against that benchmark's root. :func:`load_dialogs` reads a file and checks every episode
against a :class:`WayDataset` root before anything is scored; :func:`swap_dialogs` makes the
control, the same episodes with each dialog taken from another spot of the same building.
Data layer: no torch, no rclpy.
"""

from __future__ import annotations

from dataclasses import replace
import json
from pathlib import Path

from dialoc_ros.data.way import Episode, Location, read_episodes, WayDataset, WayFormatError

HANDWRITTEN_DIR = Path(__file__).resolve().with_name('handwritten')
# The benchmark the bundled file was written for (its README has the exact command).
BUNDLED = HANDWRITTEN_DIR / 'valUnseen_seed17.json'
BUNDLED_NAME = 'handwritten'
# A pixel of the file may differ from allScans_Node2pix.json by rounding only.
PIXEL_TOLERANCE_PX = 1.0


def resolve_dialogs_path(name: str | Path) -> Path:
    """Return the file ``name`` names: a path, or ``handwritten`` for the bundled file."""
    return BUNDLED if str(name) == BUNDLED_NAME else Path(name)


def _check_location(where: str, field: str, location: Location, nodes: dict[str, Location],
                    root: Path) -> None:
    node = nodes.get(location.viewpoint)
    if node is None:
        raise WayFormatError(f'{where}: field {field}: viewpoint {location.viewpoint} is not a '
                             f'node of this scan in {root / "floorplans/allScans_Node2pix.json"}'
                             ' (written for another benchmark?)')
    if node.floor != location.floor:
        raise WayFormatError(f'{where}: field {field}: floor {location.floor}, but viewpoint '
                             f'{location.viewpoint} is on floor {node.floor}')
    dx = abs(node.pixel_xy[0] - location.pixel_xy[0])
    dy = abs(node.pixel_xy[1] - location.pixel_xy[1])
    if max(dx, dy) > PIXEL_TOLERANCE_PX:
        raise WayFormatError(f'{where}: field {field}: pixel {list(location.pixel_xy)} is not '
                             f'the pixel {list(node.pixel_xy)} of viewpoint {location.viewpoint}')


def check_episode(episode: Episode, dataset: WayDataset, where: str,
                  scans: set[str] | None = None) -> None:
    """
    Check one episode against ``dataset``; raise :class:`WayFormatError` at the first problem.

    The scan must exist (and be one of ``scans`` when given), every viewpoint of the ground
    truth and the paths must be a node of the scan on the floor and pixel stated, there is one
    ``detailedNavPath`` entry per observer turn, and the last move is the final location.
    """
    where = f'{where}: episode {episode.episode_id}'
    if episode.scan not in dataset.scans:
        raise WayFormatError(f"{where}: field 'scanName': scan {episode.scan} is not in "
                             f'{dataset.root} (written for another benchmark?)')
    if scans is not None and episode.scan not in scans:
        raise WayFormatError(f"{where}: field 'scanName': scan {episode.scan} has no episode in "
                             'this split of the dataset root (a building of another split?)')
    if episode.final is None:
        raise WayFormatError(f"{where}: field 'finalLocation' is missing (a test set needs its "
                             'ground truth)')
    nodes = dataset.node_pixels(episode.scan)
    geodesic = dataset.geodesic(episode.scan)
    _check_location(where, 'finalLocation', episode.final, nodes, dataset.root)
    if episode.final.viewpoint not in geodesic:
        raise WayFormatError(f"{where}: field 'finalLocation': viewpoint "
                             f'{episode.final.viewpoint} has no geodesic distances in '
                             f'{dataset.root / "geodistance_nodes.json"}')
    for i, vp in enumerate(episode.nav_path):
        if vp not in nodes:
            raise WayFormatError(f"{where}: field 'navPath'[{i}]: viewpoint {vp} is not a node "
                                 'of this scan')
    if len(episode.detailed_nav_path) != episode.num_turns:
        raise WayFormatError(f"{where}: field 'detailedNavPath' has "
                             f'{len(episode.detailed_nav_path)} entries for '
                             f'{episode.num_turns} observer turns (one list per turn)')
    for t, steps in enumerate(episode.detailed_nav_path):
        for s, step in enumerate(steps):
            _check_location(where, f"'detailedNavPath'[{t}][{s}]", step, nodes, dataset.root)
    last = episode.turn_location(episode.num_turns - 1)
    if last.viewpoint != episode.final.viewpoint:
        raise WayFormatError(f"{where}: field 'detailedNavPath': the last move ends at "
                             f'{last.viewpoint}, not at finalLocation {episode.final.viewpoint}')


def load_dialogs(path: Path | str, dataset: WayDataset, split: str | None = None
                 ) -> list[Episode]:
    """
    Read a hand-written dialog file and check every episode against ``dataset``.

    ``path`` may be ``handwritten`` for the bundled file. With ``split``, every scan must be
    one of that split's buildings in ``dataset``. Returns the episodes, scored as any split's.
    """
    path = resolve_dialogs_path(path)
    episodes = read_episodes(path)
    if not episodes:
        raise WayFormatError(f'{path}: no episodes')
    scans = {e.scan for e in dataset.episodes(split)} if split is not None else None
    for episode in episodes:
        check_episode(episode, dataset, str(path), scans)
    return episodes


def _spot_distance_px(a: Episode, b: Episode) -> float:
    """Pixel distance of the final spots, infinite across floors (one scale per scan)."""
    fa, fb = a.final, b.final
    if fa is None or fb is None or fa.floor != fb.floor:
        return float('inf')
    return float(((fa.pixel_xy[0] - fb.pixel_xy[0]) ** 2 +
                  (fa.pixel_xy[1] - fb.pixel_xy[1]) ** 2) ** 0.5)


def swap_pairs(episodes: list[Episode]) -> dict[str, str]:
    """
    Pick, for each episode, the episode whose dialog it gets: recipient id to donor id.

    Within each scan the episodes, in episodeId order, are rotated by a shift k (a derangement
    for any 0 < k < n): the shift whose closest recipient/donor pair of final spots is farthest
    apart, the smallest such k on ties; recipient and donor never share a final viewpoint. No
    random draw, so the same episodes always give the same pairs.
    """
    by_scan: dict[str, list[Episode]] = {}
    for e in episodes:
        by_scan.setdefault(e.scan, []).append(e)
    pairs: dict[str, str] = {}
    for scan, group in sorted(by_scan.items()):
        group = sorted(group, key=lambda e: e.episode_id)
        n = len(group)
        best_k, best_gap = 0, -1.0
        for k in range(1, n):
            donors = [group[(i + k) % n] for i in range(n)]
            if any(d.final is None or r.final is None or d.final.viewpoint == r.final.viewpoint
                   for r, d in zip(group, donors)):
                continue
            gap = min(_spot_distance_px(r, d) for r, d in zip(group, donors))
            if gap > best_gap:
                best_k, best_gap = k, gap
        if best_k == 0:
            raise ValueError(f'scan {scan}: cannot swap dialogs among {n} episode(s): it needs '
                             'at least two, at different final spots')
        for i, r in enumerate(group):
            pairs[r.episode_id] = group[(i + best_k) % n].episode_id
    return pairs


def _path_for_turns(episode: Episode, num_turns: int) -> tuple[tuple[Location, ...], ...]:
    """Give the ground truth after each of ``num_turns`` turns, aligned on the last turn."""
    own = [episode.turn_location(t) for t in range(episode.num_turns)]
    return tuple((own[max(0, len(own) - num_turns + t)],) for t in range(num_turns))


def swap_dialogs(episodes: list[Episode]) -> list[Episode]:
    """
    Make the control: each episode keeps id, scan and ground truth, gets another's dialog.

    The donor is another episode of the same scan at a different spot (:func:`swap_pairs`).
    The final location is unchanged; since the donor's dialog may have another number of
    turns, the ground truth after each turn is the episode's own, aligned on the last turn
    (earlier turns of a longer dialog repeat the episode's first location).
    """
    by_id = {e.episode_id: e for e in episodes}
    pairs = swap_pairs(episodes)
    out = []
    for e in episodes:
        donor = by_id[pairs[e.episode_id]]
        out.append(replace(e, dialog=donor.dialog, paraphrased_dialog=None,
                           detailed_nav_path=_path_for_turns(e, donor.num_turns)))
    return out


def dialogs_for_eval(path: Path | str, dataset: WayDataset, split: str, swap: bool,
                     out: Path | str) -> list[Episode]:
    """
    Return the episodes of ``dialoc eval --dialogs``: loaded, checked, swapped if asked.

    Writes ``out/dialogs.json`` saying which file was evaluated and, for the control, which
    episode's dialog each episode got, so that a metrics folder says what it scored.
    """
    path = resolve_dialogs_path(path)
    episodes = load_dialogs(path, dataset, split)
    record: dict = {'dialogs': str(path), 'split': split, 'num_episodes': len(episodes),
                    'swapped': swap}
    if swap:
        record['dialog_from'] = swap_pairs(episodes)
        episodes = swap_dialogs(episodes)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'dialogs.json').write_text(json.dumps(record, indent=1) + '\n', encoding='utf-8')
    return episodes
