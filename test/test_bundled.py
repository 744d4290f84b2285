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

"""The bundled checkpoint: it loads as ``default`` from a bare clone and grounds room names."""

from dataclasses import replace

from dialoc_ros.data.synth.buildings import make_building, scan_name
from dialoc_ros.data.synth.render import render_floorplan
from dialoc_ros.data.way import map_to_rgb
from dialoc_ros.model import checkpoint
from dialoc_ros.model.config import preset, PretrainConfig
from dialoc_ros.model.data import normalise, resize_map
from dialoc_ros.model.fact_filter import SLOTS
from dialoc_ros.model.map_labels import floor_labels, ROOM_CLASSES
from dialoc_ros.model.pretrain import _STREAM
from dialoc_ros.model.room_reader import model_room_input
import numpy as np
import pytest
import torch

# Pre-training's stream under seed 7: the benchmarks use stream 0, `dialoc pretrain` seed 1000.
_BUILDINGS = PretrainConfig(seed=7, two_floor_share=0.0)


@pytest.fixture(scope='module')
def bundled():
    """Load the packaged checkpoint the way ``--checkpoint default`` does."""
    return checkpoint.load('default')


def test_bundled_checkpoint_is_the_documented_model(bundled):
    """Check ``default`` is DiaLoc-e of the tiny-cpu-bayes preset, loadable with no other file."""
    model, config, meta = bundled
    assert (config.model.arch, config.model.mode, config.model.accumulate) == \
        ('dialoc', 'e', 'bayes')
    recipe = preset('tiny-cpu-bayes')
    # It reads the rooms from the map: the parsed room facts, the room reader's types and the
    # object reader's furniture kinds.
    assert config.model.room_facts and config.model.room_types and config.model.room_objects
    assert not config.model.room_pool
    # And (stage 12) a second pair for lidar maps (rooms.is_lidar_map), trained on lidar-SLAM
    # rooms and added untrained beside the first.
    assert config.model.lidar_readers
    for reader in (model.room_reader, model.room_object_reader, model.lidar_room_reader,
                   model.lidar_object_reader):
        assert reader is not None and not reader.training
    # And (stage 13) the fact filter: the turn reader it carries, at weight 1, reading (stage
    # 14) every slot, a room's neighbours through its doorways among them.
    assert config.model.fact_weight == 1.0 and model.fact_reader is not None
    assert model.fact_reader.slots == list(SLOTS) and ('through', 'kitchen') in SLOTS
    assert config.model.fact_floors                   # and it weighs the floors (round 88)
    assert replace(config.model, vit_weights='', room_facts=False, room_types=False,
                   room_reader='', room_objects=False, room_object_reader='',
                   lidar_readers=False, lidar_room_reader='', lidar_object_reader='',
                   fact_weight=0.0, fact_floors=False) == recipe.model
    # scripts/rebuild_checkpoint.sh's last training stage (RX8, stage 11): stage 10 (stage 9, the
    # preset's fine-tunes with the rooms and their furniture read from the map and one epoch on
    # each of three mixtures of building families, map styles and wordings) one epoch on the
    # seed-120 mixture's 4000 dialogs with readers trained longer on five map styles, its ViT
    # frozen (lr 1e-4, the evidence loss at 1, training seed 21).
    assert config.train.target == 'posterior' and config.train.encoder_lr_scale == 0
    assert (config.train.epochs, config.train.seed, config.train.paraphrase_p) == (1, 21, 0.0)
    assert (config.train.train_skip, config.train.train_limit) == (0, 4000)
    assert config.train.lr == 1.0e-4 and config.train.evidence_weight == 1.0
    assert config.train.map_style == 'mixed:floorplan,occupancy,slam,grey,mono'
    assert config.train.init and meta['epoch'] == 1 and config.train.floor_weight == 0
    assert config.train.select_root == 'data/fam74w' and config.train.select_decode == 'acc5'
    assert not model.training and {'epoch', 'metrics', 'versions'} <= set(meta)


def _floors(count: int):
    """Yield (building, floor) of the first ``count`` buildings of the pre-training stream."""
    for index in range(count):
        rng = np.random.default_rng([_BUILDINGS.seed, _STREAM, index])
        name = scan_name(rng)
        building = make_building(rng, name, 2 if rng.random() < _BUILDINGS.two_floor_share else 1)
        for floor in building.floors:
            yield building, floor


def room_name_lift(model, text_encoder, buildings: int = 6) -> np.ndarray:
    """
    Say "this is a <room type>" as a first turn, once per room type of each floor.

    Returns, per question, the belief's mass on cells of that room type divided by their share
    of the building's cells: 1 is a belief that ignores the room's name.
    """
    lifts = []
    grid = tuple(4 * g for g in model.vit.patch_embed.grid_size)      # the heatmap's cells
    for building, floor in _floors(buildings):
        rgb = map_to_rgb(render_floorplan(building, floor))
        parsed = model_room_input(model, rgb, building.px_per_m)[None] \
            if model.config.room_facts else None
        encoded = model.encode(normalise(resize_map(rgb, model.input_hw)[None]), parsed)
        rooms = floor_labels(building, floor, grid)[0]
        inside = rooms > 0
        names = sorted({ROOM_CLASSES[i] for i in np.unique(rooms[inside])} - {'hallway'})
        for name in names:
            turn = ('Locator: hello! where are you right now?\n'
                    f'Observer: pretty sure this is a {name}')
            features, mask = text_encoder([turn], model.config.max_turn_tokens)
            state = model.step(encoded, model.initial_state(encoded), features, mask)
            logits = model.heatmap(state)[0]
            belief = torch.softmax(logits.flatten(), 0).view_as(logits).numpy()
            match = rooms == ROOM_CLASSES.index(name)
            lifts.append(belief[match].sum() / (match.sum() / inside.sum()))
    return np.array(lifts)


def test_bundled_checkpoint_grounds_room_names(bundled, text_encoder):
    """Check naming the room lifts the belief on rooms of that type above their share."""
    model = bundled[0]
    with torch.no_grad():
        lifts = room_name_lift(model, text_encoder)
    assert len(lifts) >= 30
    assert lifts.mean() > 1.2 and (lifts > 1).mean() > 0.6
