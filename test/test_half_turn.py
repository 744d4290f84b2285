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


"""The half-turn reading: each dialog read again on its map turned half a turn."""

from dataclasses import replace

from dialoc_ros.model.config import preset
from dialoc_ros.model.data import Batch
from dialoc_ros.model.evaluate import combine_readings, half_turn_logits
from dialoc_ros.model.factory import build_model
import pytest
import torch


def _batch(maps: torch.Tensor, texts: torch.Tensor, masks: torch.Tensor,
           rooms: torch.Tensor) -> Batch:
    """Return a batch holding only what a reading uses (the rest empty)."""
    empty = torch.zeros(0)
    fields = {f: empty for f in Batch.__dataclass_fields__}
    return Batch(**{**fields, 'maps': maps, 'texts': texts, 'text_masks': masks,
                    'rooms': rooms})


def test_combined_readings_are_beliefs_of_the_two():
    """Check the mean and the geometric rule against their definitions, and a bad rule."""
    torch.manual_seed(0)
    a, b = torch.randn(2, 3, 4, 5), torch.randn(2, 3, 4, 5)
    pa = torch.softmax(a.flatten(-2), -1).view_as(a)
    pb = torch.softmax(b.flatten(-2), -1).view_as(b)
    mean = combine_readings(a, b, 'mean')
    assert torch.allclose(mean, (pa + pb) / 2, atol=1e-6)
    geometric = combine_readings(a, b, 'geometric')
    assert torch.allclose(geometric.flatten(-2).sum(-1), torch.ones(2, 3), atol=1e-5)
    expected = (pa * pb).sqrt()
    assert torch.allclose(geometric, expected / expected.sum((-2, -1), keepdim=True), atol=1e-6)
    assert torch.allclose(combine_readings(a, a, 'geometric'), pa, atol=1e-6)
    assert not torch.allclose(mean, geometric)
    with pytest.raises(ValueError, match="half turn 'max': expected one of mean, geometric"):
        combine_readings(a, b, 'max')


def test_the_turned_reading_is_in_the_frame_of_the_map_as_given():
    """Check that a turned map read turned is the plain reading turned (the rooms turn too)."""
    config = replace(preset('test').model, room_facts=True)
    torch.manual_seed(0)
    model = build_model(config).eval()
    torch.nn.init.normal_(model.room_writer.linear.weight)     # the rooms must count
    maps = torch.randn(2, 3, *model.input_hw)
    texts = torch.randn(2, 2, 5, config.text_dim)
    masks = torch.ones(2, 2, 5, dtype=torch.bool)
    rooms = torch.randint(0, 3, (2, 4, *config.cell_hw))
    with torch.no_grad():
        plain = model(maps, texts, masks, rooms=rooms)
        turned = half_turn_logits(model, maps, _batch(maps, texts, masks, rooms))
        again = half_turn_logits(model, maps.flip((-2, -1)),
                                 _batch(maps, texts, masks, rooms.flip((-2, -1))))
    assert turned.shape == plain.shape
    assert not torch.allclose(turned, plain, atol=1e-4)      # the model reads orientation
    assert torch.allclose(again, plain.flip((-2, -1)), atol=1e-5)
