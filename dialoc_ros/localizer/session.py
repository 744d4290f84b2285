"""
A localizer session: one map, one dialog, one belief refined turn by turn. Knows no ROS.

The map is encoded once when it is set (the ViT's V); each turn then costs one text encoding,
the fusion blocks and the head, as DiaLoc-e was designed to. After every turn the session
reports the belief on the map's own pixel grid, the most probable waypoint, the belief's spatial
covariance in metres, and the top-k distinct waypoint hypotheses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import re
import time

from dialoc_ros.localizer.maps import GridMap, MapError
from dialoc_ros.model import checkpoint
from dialoc_ros.model.data import dialog_text, normalise, resize_map
from dialoc_ros.model.text import TextEncoder
import numpy as np
import torch
import torch.nn.functional as F

MAX_TURN_CHARS = 4000                     # far beyond any token limit; cut before tokenising
_CONTROL = re.compile(r'[\x00-\x08\x0b-\x1f\x7f-\x9f\u200b-\u200f\u2028\u2029\ufeff]')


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
    return text, notes


@dataclass
class Belief:
    """What the session believes after a turn. Positions are map-frame metres."""

    turn: int                                 # turns applied so far
    heatmap: np.ndarray                       # float32 [rows, cols] on the map, peak 1
    probabilities: np.ndarray                 # float32 [h, w] softmax at the model's size
    pose_xy: tuple[float, float]              # the most probable waypoint
    covariance_xy: np.ndarray                 # [2, 2] metres^2, never NaN
    hypotheses: list[tuple[float, float, float]]   # (x, y, belief) distinct, best first
    latency_s: float
    warnings: list[str] = field(default_factory=list)


class LocalizerSession:
    """DiaLoc on one map and one dialog at a time."""

    def __init__(self, checkpoint_path: str = 'default', device: str = 'cpu', top_k: int = 5,
                 waypoint_spacing_m: float = 2.0, separation_m: float = 2.0,
                 text_encoder: TextEncoder | None = None):
        self.device = torch.device(device)
        self.model, self.config, self.meta = checkpoint.load(checkpoint_path, device=self.device)
        self.checkpoint = str(checkpoint.resolve(checkpoint_path))
        self.text = text_encoder or TextEncoder.shared(self.config.model.text_encoder,
                                                       self.device)
        self.top_k = top_k
        self.waypoint_spacing_m = waypoint_spacing_m
        self.separation_m = separation_m
        self.map: GridMap | None = None
        self.waypoints_xy = np.zeros((0, 2))
        self._waypoint_px = np.zeros((0, 2))
        self._encoded: torch.Tensor | None = None
        self._state: torch.Tensor | None = None
        self._turns: list[str] = []
        self._warned_truncation = False
        self.map_encode_s = 0.0

    @property
    def turns(self) -> int:
        """Count the turns applied since the map was set or the session reset."""
        return len(self._turns)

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
        size = self.model.input_hw
        image = resize_map(grid.rgb, size)[None].to(self.device)
        self._encoded = self.model.encode_map(normalise(image))
        self.map = grid
        self.map_encode_s = time.perf_counter() - started
        self.set_waypoints(None)
        self.reset()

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
        return dropped

    def reset(self) -> None:
        """Forget the dialog; keep the map. The next turn starts a new belief."""
        self._turns = []
        self._state = None if self._encoded is None else self.model.initial_state(self._encoded)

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
        belief = self._belief(logits)
        belief.warnings = warnings
        belief.latency_s = time.perf_counter() - started
        return belief

    def _belief(self, logits: torch.Tensor) -> Belief:
        grid = self.map
        assert grid is not None
        h, w = logits.shape
        probs = torch.softmax(logits.flatten(), 0).view(h, w)
        up = F.interpolate(probs[None, None], size=(grid.rows, grid.cols), mode='bilinear',
                           align_corners=False)[0, 0]
        heat = (up / up.max().clamp(min=1e-12)).cpu().numpy().astype(np.float32)
        row, col = divmod(int(torch.argmax(up)), grid.cols)
        peak_xy = grid.pixels_to_metres(np.array([col + 0.5]), np.array([row + 0.5]))[0]
        nearest = int(np.argmin(((self.waypoints_xy - peak_xy) ** 2).sum(1)))
        pose = tuple(float(v) for v in self.waypoints_xy[nearest])
        p = probs.cpu().numpy().astype(np.float64)
        cells_c = (np.arange(w) + 0.5) * grid.cols / w
        cells_r = (np.arange(h) + 0.5) * grid.rows / h
        cc, rr = np.meshgrid(cells_c, cells_r)
        xy = grid.pixels_to_metres(cc.ravel(), rr.ravel())
        weights = p.ravel() / p.sum()
        mean = weights @ xy
        d = xy - mean
        cov = (d * weights[:, None]).T @ d
        cell_m = grid.resolution_m * max(grid.cols / w, grid.rows / h)
        cov = cov + np.eye(2) * (cell_m ** 2 / 12.0 + 1e-6)
        cov = np.where(np.isfinite(cov), cov, np.eye(2))
        px = np.clip(self._waypoint_px.round().astype(int), 0,
                     [grid.cols - 1, grid.rows - 1])
        scores = heat[px[:, 1], px[:, 0]]
        hypotheses: list[tuple[float, float, float]] = []
        order = [nearest] + [int(i) for i in np.argsort(-scores, kind='stable') if i != nearest]
        for i in order:                        # the pose first, then by belief, kept apart
            x, y = self.waypoints_xy[i]
            if all(math.hypot(x - hx, y - hy) >= self.separation_m for hx, hy, _ in hypotheses):
                hypotheses.append((float(x), float(y), float(scores[i])))
                if len(hypotheses) == self.top_k:
                    break
        return Belief(self.turns, heat, p.astype(np.float32), pose, cov, hypotheses, 0.0)
