"""The bundled checkpoint: it loads as ``default`` from a bare clone and grounds room names."""

from dataclasses import replace

from dialoc_ros.data.synth.buildings import make_building, scan_name
from dialoc_ros.data.synth.render import render_floorplan
from dialoc_ros.data.way import map_to_rgb
from dialoc_ros.model import checkpoint
from dialoc_ros.model.config import preset
from dialoc_ros.model.data import normalise, resize_map
from dialoc_ros.model.pretrain import floor_labels, ROOM_CLASSES
import numpy as np
import pytest
import torch

# Buildings of the generator's stream 200: neither benchmark (0) nor pre-training (100) has them.
_STREAM = 200


@pytest.fixture(scope='module')
def bundled():
    """Load the packaged checkpoint the way ``--checkpoint default`` does."""
    return checkpoint.load('default')


def test_bundled_checkpoint_is_the_documented_model(bundled):
    """Check ``default`` is DiaLoc-e of the tiny-cpu preset, loadable with no other file."""
    model, config, meta = bundled
    assert (config.model.arch, config.model.mode) == ('dialoc', 'e')
    tiny = preset('tiny-cpu')
    assert replace(config.model, vit_weights='') == tiny.model
    assert config.train.map_style == 'mixed' and config.train.epochs == tiny.train.epochs
    assert not model.training and {'epoch', 'metrics', 'versions'} <= set(meta)


def room_name_lift(model, text_encoder, buildings: int = 6) -> np.ndarray:
    """
    Say "this is a <room type>" as a first turn, once per room type of each floor.

    Returns, per question, the belief's mass on cells of that room type divided by their share
    of the building's cells: 1 is a belief that ignores the room's name.
    """
    lifts = []
    for index in range(buildings):
        rng = np.random.default_rng([7, _STREAM, index])
        building = make_building(rng, scan_name(rng), 1)
        floor = building.floors[0]
        rooms = floor_labels(building, floor, (56, 56))[0]
        image = normalise(resize_map(map_to_rgb(render_floorplan(building, floor)),
                                     model.input_hw)[None])
        encoded = model.encode_map(image)
        inside = rooms > 0
        names = sorted({ROOM_CLASSES[i] for i in np.unique(rooms[inside])} - {'hallway'})
        for name in names:
            turn = ('Locator: hello! where are you right now?\n'
                    f'Observer: pretty sure this is a {name}')
            features, mask = text_encoder([turn], model.config.max_turn_tokens)
            state = model.step(encoded, model.initial_state(encoded), features, mask)
            belief = torch.softmax(model.heatmap(state).flatten(), 0).view(56, 56).numpy()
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
