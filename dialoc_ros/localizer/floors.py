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
A localizer session over every floor of a building: one map per floor, one belief over all.

Each floor has its own :class:`~dialoc_ros.localizer.session.LocalizerSession` (one model and
one text encoder serve them all), and each turn is read on every floor's map. The floors are
weighed by their log mass (:class:`dialoc_ros.data.floors.FloorMass`): each turn adds the
floor's marginal likelihood under the model's Bayes filter and the likelihood of the turn's
floor words ("upstairs", "ground floor", "level 2"); with ``model.fact_floors`` each share is
also weighed by what the fact filter's evidence is worth on that floor. The belief over the
building is a floor's share times that floor's own belief; the pose is decoded on the most
probable floor (``pick='likeliest'``), or on the floor whose share times its confidence (the
belief within 5 m of its pose) is highest (``'joint'``,
:func:`dialoc_ros.data.floors.pick_floor`). Floors are listed from the lowest, the first being
the ground floor (level 0) unless levels are given. Knows no ROS.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Sequence

from dialoc_ros.data.floors import (
    check_floor_pick, DEFAULT_FLOOR_PICK, FloorMass, pick_floor, weigh_shares)
from dialoc_ros.localizer.maps import GridMap, MapError
from dialoc_ros.localizer.session import Belief, LocalizerSession
from dialoc_ros.model.floors import turn_log_evidence
import numpy as np
import torch


@dataclass
class BuildingBelief:
    """What the session believes after a turn, over every floor."""

    turn: int
    floor: str                              # the floor the belief picks
    shares: dict[str, float]                # each floor's share of the belief, summing to 1
    beliefs: dict[str, Belief]              # each floor's own belief (given that floor)
    named: bool                             # some turn's words named the floor

    @property
    def picked(self) -> Belief:
        """Return the picked floor's belief (its pose, hypotheses, heatmap)."""
        return self.beliefs[self.floor]

    @property
    def confidence(self) -> float:
        """Return the belief mass near the pose over the whole building."""
        return self.shares[self.floor] * self.picked.confidence


class _EvidenceModel:
    """The model as a floor's session sees it: ``step`` also keeps the turn's evidence E_t."""

    def __init__(self, model):
        self._model = model
        self.evidence: torch.Tensor | None = None

    def __getattr__(self, name: str):
        return getattr(self._model, name)

    def __call__(self, *args, **kwargs):
        """Run the model itself (its forward)."""
        return self._model(*args, **kwargs)

    def step(self, v, state, text, text_mask):
        """Advance the state as the model does, keeping the Bayes filter's evidence."""
        state, self.evidence = self._model.step_evidence(v, state, text, text_mask)
        return state


class MultiFloorSession:
    """DiaLoc on every floor map of one building and one dialog at a time."""

    def __init__(self, session: LocalizerSession, floors: Sequence[str],
                 levels: Sequence[int] | None = None, pick: str = DEFAULT_FLOOR_PICK):
        """
        Serve ``floors`` (names, lowest first) with ``session``'s model and settings.

        ``session`` must not have a map yet; it becomes the first floor's. ``levels`` are the
        floors' levels for the floor words (default 0, 1, ...: the first is the ground floor).
        ``pick`` says how the floor to answer on is picked (above).
        """
        self.pick = check_floor_pick(pick)
        names = [str(f) for f in floors]
        if not names or len(set(names)) != len(names) or not all(names):
            raise ValueError(f'floors {names}: expected distinct, non-empty names')
        levels = list(range(len(names))) if levels is None else [int(v) for v in levels]
        if len(levels) != len(names):
            raise ValueError(f'{len(levels)} levels for {len(names)} floors')
        self.names = names
        self.mass = FloorMass(levels)
        self.sessions: dict[str, LocalizerSession] = {}
        model = session.model
        for name in names:
            floor = session if not self.sessions else copy.copy(session)
            floor.model = _EvidenceModel(model)
            floor.reset()
            self.sessions[name] = floor
        self._level: dict[str, float] = {}
        self.last: BuildingBelief | None = None

    def __getitem__(self, floor: str) -> LocalizerSession:
        """Return ``floor``'s own session; a KeyError names the floors there are."""
        if floor not in self.sessions:
            raise KeyError(f'no floor {floor!r}; the floors are {", ".join(self.names)}')
        return self.sessions[floor]

    @property
    def turns(self) -> int:
        """Count the turns applied since the last map was set or the session reset."""
        return self.sessions[self.names[0]].turns

    @property
    def missing(self) -> list[str]:
        """Return the floors that have no map yet."""
        return [n for n in self.names if self.sessions[n].map is None]

    def set_map(self, floor: str, grid: GridMap) -> None:
        """Use ``grid`` as ``floor``'s map; the dialog starts again on every floor."""
        self[floor].set_map(grid)
        self.reset()

    def set_waypoints(self, floor: str, xy_m: np.ndarray | None) -> int:
        """Use these candidate locations on ``floor`` (see LocalizerSession.set_waypoints)."""
        return self[floor].set_waypoints(xy_m)

    def reset(self) -> None:
        """Forget the dialog on every floor; keep the maps."""
        for s in self.sessions.values():
            s.reset()
        self.mass.reset()
        self._level = {}
        self.last = None

    @torch.no_grad()
    def add_turn(self, text: str) -> BuildingBelief:
        """Apply one turn on every floor and return the belief over the building."""
        if self.missing:
            raise MapError(f'a turn needs every floor\'s map; missing: {", ".join(self.missing)}')
        beliefs, evidence = {}, []
        for name in self.names:
            beliefs[name] = self.sessions[name].add_turn(text)
            evidence.append(self._log_evidence(name))
        shares = self.mass.add_turn(evidence, text)
        if self.sessions[self.names[0]].config.model.fact_floors:
            shares = weigh_shares(shares, [self.sessions[n].fact_log_worth for n in self.names])
        floor = self.names[pick_floor(shares, [beliefs[n].confidence for n in self.names],
                                      self.pick)]
        self.last = BuildingBelief(self.turns, floor,
                                   {n: float(p) for n, p in zip(self.names, shares)}, beliefs,
                                   self.mass.named)
        return self.last

    def _log_evidence(self, floor: str) -> float:
        """Return the turn's log marginal likelihood of ``floor`` (data.floors: the choice)."""
        session = self.sessions[floor]
        model = session.model
        evidence = None if model.evidence is None else model.evidence[None]
        value = float(turn_log_evidence(model.heatmap(session.state)[None], evidence)[0, 0])
        if evidence is not None:              # Bayes filter: the turn's log Z itself
            return value
        before = self._level.get(floor, 0.0)  # other models: the heatmap's level is the mass
        self._level[floor] = value
        return value - before
