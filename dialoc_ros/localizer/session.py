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
A localizer session: one map, one dialog, one belief refined turn by turn. Knows no ROS.

The map is encoded once when it is set (the ViT's V); each turn then costs one text encoding,
the fusion blocks and the head, as DiaLoc-e was designed to. After every turn the session
reports the belief on the map's own pixel grid, the waypoint it decodes to (``decode``: one of
the scoring layer's ``DECODERS``), the belief's spatial covariance in metres, the top-k distinct
waypoint hypotheses and a confidence (the belief mass near the pose). With ``free_space_only``
the belief is first restricted to where a person can be: the map's free cells.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import re
import time
from typing import Callable

import cv2
from dialoc_ros.data.rooms import parse_rooms, Rooms
from dialoc_ros.data.scoring import BeliefDecoder, DECODERS
from dialoc_ros.data.way import ScanNodes
from dialoc_ros.localizer import DEFAULT_DECODE, DEFAULT_RUNTIME, DEFAULT_TEXT_PRECISION
from dialoc_ros.localizer.maps import GridMap, MapError
from dialoc_ros.model import checkpoint, fact_filter
from dialoc_ros.model.data import dialog_text, normalise, resize_map
from dialoc_ros.model.ort_graphs import resolve_runtime
from dialoc_ros.model.room_reader import model_room_input
from dialoc_ros.model.text import check_text_precision, text_cache_dir, TextEncoder
from dialoc_ros.model.train import pick_device
import numpy as np
import torch

MAX_TURN_CHARS = 4000                     # far beyond any token limit; cut before tokenising
DEFAULT_CONFIDENCE_RADIUS_M = 5.0
# Hypotheses nearer each other than the acc5 radius share most of the mass it counts: to a user
# or a planner they are one place, so the distinct ones are at least that far apart.
DEFAULT_SEPARATION_M = 5.0
WARM_UP_TURN = 'I am in a room with a door.'    # read once on a session's first map, forgotten
_CONTROL = re.compile(r'[\x00-\x08\x0b-\x1f\x7f-\x9f\u200b-\u200f\u2028\u2029\ufeff]')
_SPEAKER = re.compile(r'^\s*(locator|observer)\s*:', re.IGNORECASE)
# What a hypothesis's value is under each decode: the score that ranks the hypotheses (the
# pose first, the rest best first, at least the separation apart).
HYPOTHESIS_VALUES = {'argmax': 'belief at the waypoint, peak 1 (the pose: nearest the peak)',
                     'acc5': 'belief mass within 5 m', 'le': 'expected distance to the belief, m',
                     'capped': 'expected distance to the belief capped at 7.5 m, m'}


class TurnError(ValueError):
    """A turn that cannot be applied (empty after cleaning)."""


def clean_turn(text: str) -> tuple[str, list[str]]:
    """
    Make a turn safe for the tokenizer; return the text and warnings about what changed.

    Control and invisible characters become spaces, runs of blanks fold, and text past
    ``MAX_TURN_CHARS`` is cut (the text encoder keeps far fewer tokens anyway).
    """
    notes = []
    if _CONTROL.search(text):
        text = _CONTROL.sub(' ', text)
        notes.append('control characters replaced by spaces')
    if '\ufffd' in text:
        notes.append('text has undecodable bytes (U+FFFD); sent as is')
    if len(text) > MAX_TURN_CHARS:
        notes.append(f'turn of {len(text)} characters cut to {MAX_TURN_CHARS}')
        text = text[:MAX_TURN_CHARS]
    text = '\n'.join(' '.join(line.split()) for line in text.splitlines()).strip()
    if not text:
        raise TurnError('empty turn (nothing but whitespace or control characters)')
    if not any(_SPEAKER.sub('', line).strip() for line in text.splitlines()):
        raise TurnError('turn has speaker prefixes (Locator:, Observer:) but no words')
    return text, notes


@dataclass
class Belief:
    """
    What the session believes after a turn. Positions are map-frame metres.

    ``heatmap`` (float32 [rows, cols] on the map's pixel grid, peak 1) is built on first use:
    on a large map it is the costliest part of a turn, and the pose does not need it.
    """

    turn: int                                 # turns applied so far
    make_heatmap: Callable[[], np.ndarray] = field(repr=False, compare=False)
    probabilities: np.ndarray                 # float32 [h, w] the model's softmax, unrestricted
    pose_xy: tuple[float, float]              # the waypoint the belief decodes to
    covariance_xy: np.ndarray                 # [2, 2] metres^2, never NaN
    hypotheses: list[tuple[float, float, float]]   # (x, y, value) distinct, best first
    latency_s: float
    confidence: float = 0.0                   # belief mass within confidence_radius_m of pose
    free_mass: float = 1.0                    # share of the model's belief on free space
    warnings: list[str] = field(default_factory=list)
    heard: list[str] = field(default_factory=list)   # the fact filter's reading of the turn
    _heatmap: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def heatmap(self) -> np.ndarray:
        """Return the belief on the map's pixel grid, float32, zero off free space, peak 1."""
        if self._heatmap is None:
            self._heatmap = self.make_heatmap()
        return self._heatmap


class LocalizerSession:
    """DiaLoc on one map and one dialog at a time."""

    def __init__(self, checkpoint_path: str = 'default', device: str = 'cpu', top_k: int = 5,
                 waypoint_spacing_m: float = 2.0,
                 separation_m: float = DEFAULT_SEPARATION_M,
                 text_encoder: TextEncoder | None = None, decode: str = DEFAULT_DECODE,
                 free_space_only: bool = True,
                 confidence_radius_m: float = DEFAULT_CONFIDENCE_RADIUS_M,
                 text_precision: str = DEFAULT_TEXT_PRECISION,
                 runtime: str = DEFAULT_RUNTIME):
        if decode not in DECODERS:
            raise ValueError(f'decode {decode!r}: expected one of {", ".join(DECODERS)}')
        check_text_precision(text_precision)       # fp32 or int8 (ValueError)
        self.device = pick_device(device)          # 'auto', 'cpu', 'cuda[:N]' (ValueError)
        self.model, self.config, self.meta = checkpoint.load(checkpoint_path, device=self.device)
        self.checkpoint = str(checkpoint.resolve(checkpoint_path))
        # The fact filter (model.fact_weight, the reader the checkpoint carries): None, none.
        self.turn_reader = getattr(self.model, 'fact_reader', None)
        self._facts: fact_filter.FactFilter | None = None
        self._heard: list[str] = []                 # what it heard in the last turn
        # What the filter's evidence of the last turn was worth under the model's belief (a
        # floor's weight beside the others', model.fact_floors); 0 without a filter.
        self.fact_log_worth = 0.0
        name, layers = self.config.model.text_encoder, self.config.model.text_layers
        if text_encoder is None or not text_encoder.gives(name, layers, text_precision):
            # A given encoder is used only if it gives the features this checkpoint read, at
            # the precision asked for (int8 stays fp32 off the CPU: TextEncoder.precision).
            text_encoder = TextEncoder.shared(name, self.device, layers, text_precision,
                                              runtime)
        self.text = text_encoder
        self.runtime = resolve_runtime(runtime, self.device)
        from dialoc_ros.model import step_onnx

        if self.runtime == 'onnxruntime' and step_onnx.serves(self.model):
            # The model's step in ONNX Runtime graphs, shaped by a blank map's encoding (every
            # map's has the model's input size).
            self.model = step_onnx.onnx_stepped(self.model, self._blank_encoding(),
                                                self.text.dim, text_cache_dir())
        self.top_k = top_k
        self.waypoint_spacing_m = waypoint_spacing_m
        self.separation_m = separation_m
        self.decode = decode
        self.free_space_only = free_space_only
        self.confidence_radius_m = confidence_radius_m
        self.map: GridMap | None = None
        self.room_parse: Rooms | None = None      # the map's rooms, for a room-facts model
        # What the model's readers believe of each parsed room (room_reader.room_input's
        # ``reading``: 'types', 'objects'), read with the map.
        self.room_reading: dict[str, np.ndarray] = {}
        self.waypoints_xy = np.zeros((0, 2))
        self._waypoint_px = np.zeros((0, 2))
        self._decoder: tuple[BeliefDecoder, ScanNodes] | None = None
        self._encoded = None
        self._state = None                        # the model's, opaque: only passed back to it
        self._free_cells: np.ndarray | None = None    # [h, w] share of free map pixels
        self._cell_xy = np.zeros((0, 2))              # [h * w, 2] belief cell centres, metres
        self._cells_hw = (0, 0)                       # (h, w) the two above are for
        self._turns: list[str] = []
        self._warned_truncation = False
        self._warmed = False
        self.map_encode_s = 0.0

    @torch.no_grad()
    def _blank_encoding(self) -> torch.Tensor:
        """Encode a blank map (zeros, no rooms) for the shapes of the model's inputs."""
        h, w = self.model.input_hw
        image = torch.zeros(1, 3, h, w, device=self.device)
        rooms = None
        if self.config.model.room_facts:
            rooms = torch.zeros(1, self.model.config.room_channels, *self.model.config.cell_hw,
                                dtype=torch.long, device=self.device)
        return self.model.encode(image, rooms)

    @property
    def step_runtime(self) -> str:
        """Say what runs the model's step: 'onnxruntime' or 'torch'."""
        from dialoc_ros.model.step_onnx import OnnxStepped

        return 'onnxruntime' if isinstance(self.model, OnnxStepped) else 'torch'

    @property
    def turns(self) -> int:
        """Count the turns applied since the map was set or the session reset."""
        return len(self._turns)

    @property
    def state(self):
        """Return the model's state after the turns so far (opaque: pass it back to the model)."""
        if self._state is None:
            raise MapError('no map has been set')
        return self._state

    @property
    def encoded(self) -> torch.Tensor:
        """Return the map's encoding V (what ``model.step`` takes); needs a map."""
        if self._encoded is None:
            raise MapError('no map has been set')
        return self._encoded

    @torch.no_grad()
    def set_map(self, grid: GridMap) -> None:
        """Use ``grid``: encode it once, derive grid waypoints, and start a new dialog."""
        started = time.perf_counter()
        # The old map's arrays go first: on a large map they are tens of MB beside the new
        # one's parse at its peak.
        self.map, self.room_parse, self._encoded, self._state = None, None, None, None
        self.room_reading = {}
        self._facts = None
        self._decoder, self._free_cells, self._cell_xy = None, None, np.zeros((0, 2))
        self._cells_hw = (0, 0)
        size = self.model.input_hw
        image = resize_map(grid.rgb, size)[None].to(self.device)
        rooms = None
        if self.config.model.room_facts:     # read from the map at its own resolution
            self.room_parse = parse_rooms(grid.rgb, 1.0 / grid.resolution_m, grid.source)
            rooms = model_room_input(self.model, grid.rgb, 1.0 / grid.resolution_m, grid.source,
                                     self.room_parse, self.room_reading)[None].to(self.device)
        self._encoded = self.model.encode(normalise(image), rooms)
        self.map = grid
        self._cells_hw = (0, 0)
        self.set_waypoints(None)
        self.reset()
        if not self._warmed:
            self._warm_up()
        self.map_encode_s = time.perf_counter() - started

    def _warm_up(self) -> None:
        """
        Run one turn on the map and forget it, once per session.

        The first pass through the model pays costs no later turn does (the kernels' and the
        runtimes' set-up): here they fall on the first map, after its parse and encoding, not
        on the caller's first answer.
        """
        self.add_turn(WARM_UP_TURN)
        self.reset()
        self._warmed = True

    def set_waypoints(self, xy_m: np.ndarray | None) -> int:
        """
        Use these candidate locations ([N, 2] map-frame metres), or grid ones for None.

        Waypoints off the map are dropped; returns how many were. With none left the grid
        waypoints are used.
        """
        if self.map is None:
            raise MapError('waypoints need a map first')
        dropped = 0
        if xy_m is not None and len(xy_m):
            xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
            finite = np.isfinite(xy).all(1)
            px = self.map.metres_to_pixels(np.where(finite[:, None], xy, 0.0))
            keep = finite & self.map.inside(px)
            dropped = int((~keep).sum())
            xy, px = xy[keep], px[keep]
        else:
            xy = np.zeros((0, 2))
        if not len(xy):
            xy = self.map.grid_waypoints(self.waypoint_spacing_m)
            px = self.map.metres_to_pixels(xy)
        self.waypoints_xy, self._waypoint_px = xy, px
        self._decoder = None
        if self.decode != 'argmax':     # each cell's nearest waypoint, before the first turn
            decoder, nodes = self._waypoint_decoder()
            decoder.prepare(nodes, 0)
        return dropped

    def _waypoint_decoder(self) -> tuple[BeliefDecoder, ScanNodes]:
        """
        Return the scoring layer's decoder over the waypoints, as the nodes of one floor.

        A PoseArray carries no graph, so the distance between two waypoints is the straight
        line in metres (WAY scoring uses the graph's geodesic one).
        """
        if self._decoder is None or self._decoder[0].rule != self.decode:
            grid = self.map
            assert grid is not None
            xy = self.waypoints_xy
            nodes = ScanNodes('map', tuple(str(i) for i in range(len(xy))),
                              np.asarray(self._waypoint_px, dtype=np.float64),
                              np.zeros(len(xy), dtype=np.int64),
                              np.sqrt(((xy[:, None] - xy[None]) ** 2).sum(-1)))
            cell_px = max(1, int(round(max(grid.rows, grid.cols) / 256)))
            self._decoder = (BeliefDecoder(self.decode, cell_px, (grid.rows, grid.cols)),
                             nodes)
        return self._decoder

    def reset(self) -> None:
        """Forget the dialog; keep the map. The next turn starts a new belief."""
        self._turns = []
        self._state = None if self._encoded is None else self.model.initial_state(self._encoded)
        self.fact_log_worth, self._heard = 0.0, []
        if self._facts is not None:
            self._facts.reset()

    @torch.no_grad()
    def add_turn(self, text: str) -> Belief:
        """Apply one dialog turn and return the new belief."""
        if self.map is None or self._encoded is None:
            raise MapError('a turn needs a map first')
        started = time.perf_counter()
        text, warnings = clean_turn(text)
        m = self.config.model
        single = m.mode == 'single'
        limit = m.max_dialog_tokens if single else m.max_turn_tokens
        query = dialog_text(self._turns + [text]) if single else text
        if not self._warned_truncation and self.text.count_tokens(query[:limit * 12]) > limit:
            warnings.append(f'turn longer than the text encoder limit of {limit} tokens: '
                            'truncated (warned once per session)')
            self._warned_truncation = True
        features, mask = self.text([query], limit)
        state = self.model.initial_state(self._encoded) if single else self._state
        self._state = self.model.step(self._encoded, state, features, mask)
        self._turns.append(text)
        logits = self.model.heatmap(self._state)[0].float()
        if self.turn_reader is not None and not single:
            evidence = self._fact_evidence(features, mask, tuple(logits.shape)).to(logits.device)
            self.fact_log_worth = float(fact_filter.log_worth(logits, evidence))
            logits = logits + evidence
        belief = self._belief(logits)
        belief.warnings = warnings + belief.warnings
        belief.heard = self._heard
        belief.latency_s = time.perf_counter() - started
        return belief

    def _fact_evidence(self, features: torch.Tensor, mask: torch.Tensor,
                       hw: tuple[int, int]) -> torch.Tensor:
        """Add the turn to the fact filter; return its weighted log evidence on [h, w] cells."""
        said, to_room, within = self.turn_reader.read(features.float().cpu(), mask.cpu())[0]
        self._heard = fact_filter.heard(said, to_room, within)
        if self._facts is None:
            if self.room_parse is None or 'types' not in self.room_reading:
                return torch.zeros(hw)
            grid = self.map
            assert grid is not None
            self._facts = fact_filter.FactFilter(fact_filter.cell_probabilities(
                self.room_parse, self.room_reading, 1.0 / grid.resolution_m, hw))
        self._facts.update(said, to_room, within)
        evidence = self.config.model.fact_weight * self._facts.log_evidence.reshape(hw)
        return torch.from_numpy(evidence).float()

    def _cells(self, h: int, w: int) -> None:
        """Per cell of the model's [h, w] belief: its centre in metres and its free share."""
        grid = self.map
        assert grid is not None
        if self._cells_hw != (h, w):
            self._free_cells = None if grid.free is None else cv2.resize(
                grid.free.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
            cc, rr = np.meshgrid((np.arange(w) + 0.5) * grid.cols / w,
                                 (np.arange(h) + 0.5) * grid.rows / h)
            self._cell_xy = grid.pixels_to_metres(cc.ravel(), rr.ravel())
            self._cells_hw = (h, w)

    def _belief(self, logits: torch.Tensor) -> Belief:
        grid = self.map
        assert grid is not None
        h, w = logits.shape
        self._cells(h, w)
        probs = torch.softmax(logits.flatten(), 0).view(h, w).cpu().numpy()
        p = probs.astype(np.float64)
        warnings = []
        free_mass = 1.0
        restricted = p
        if self._free_cells is not None:
            free_mass = float((p * self._free_cells).sum() / max(p.sum(), 1e-300))
            if self.free_space_only:
                if free_mass > 1e-9:
                    restricted = p * self._free_cells
                else:
                    warnings.append('no belief on free space: the belief is not restricted')
        weights = restricted.ravel() / restricted.sum()
        masked = restricted is not p and grid.free is not None

        def heatmap() -> np.ndarray:
            # The belief on the map's pixel grid (cv2's bilinear resize has torch's
            # half-pixel centres), zero off free space when restricted, peak-normalised.
            up = cv2.resize(restricted.astype(np.float32), (grid.cols, grid.rows),
                            interpolation=cv2.INTER_LINEAR)
            if masked:
                up *= grid.free
            top = float(up.max())
            return np.multiply(up, np.float32(1.0 / top), out=up) if top > 0 else up
        heat = None
        if self.decode == 'argmax':           # the only decode that reads the map-sized belief
            heat = heatmap()
            row, col = divmod(int(np.argmax(heat)), grid.cols)
            px = np.clip(self._waypoint_px.round().astype(int), 0,
                         [grid.cols - 1, grid.rows - 1])
            peak_xy = grid.pixels_to_metres(np.array([col + 0.5]), np.array([row + 0.5]))[0]
            nearest = int(np.argmin(((self.waypoints_xy - peak_xy) ** 2).sum(1)))
            scores = heat[px[:, 1], px[:, 0]].astype(np.float64)
        else:                  # the decode's own score ranks the hypotheses (ties: the peak)
            decoder, nodes = self._waypoint_decoder()
            candidates, rule_scores = decoder.scores(nodes, 0, restricted)
            nearest = int(candidates[decoder.best(nodes, candidates, rule_scores, restricted)])
            scores = np.full(len(self.waypoints_xy), -np.inf)
            scores[candidates] = rule_scores
        pose = tuple(float(v) for v in self.waypoints_xy[nearest])
        xy = self._cell_xy
        mean = weights @ xy
        d = xy - mean
        cov = (d * weights[:, None]).T @ d
        cell_m = grid.resolution_m * max(grid.cols / w, grid.rows / h)
        cov = cov + np.eye(2) * (cell_m ** 2 / 12.0 + 1e-6)
        cov = np.where(np.isfinite(cov), cov, np.eye(2))
        cov = (cov + cov.T) / 2.0                 # exactly symmetric, as AMCL expects
        near = ((xy - np.asarray(pose)) ** 2).sum(1) <= self.confidence_radius_m ** 2
        confidence = float(np.clip(weights[near].sum(), 0.0, 1.0))
        hypotheses: list[tuple[float, float, float]] = []
        order = [nearest] + [int(i) for i in np.argsort(-scores, kind='stable') if i != nearest]
        sign = -1.0 if self.decode in ('le', 'capped') else 1.0     # distances: metres
        for i in order:                # the pose first, then by the decode's score, kept apart
            x, y = self.waypoints_xy[i]
            if all(math.hypot(x - hx, y - hy) >= self.separation_m for hx, hy, _ in hypotheses):
                hypotheses.append((float(x), float(y), sign * float(scores[i])))
                if len(hypotheses) == self.top_k:
                    break
        return Belief(self.turns, heatmap, probs.astype(np.float32), pose, cov, hypotheses, 0.0,
                      confidence, free_mass, warnings, _heatmap=heat)
