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

"""Message conversions and map geometry, without a ROS context."""

import array
import math

from dialoc_ros.localizer.maps import (
    from_image, from_occupancy, GridMap, load_map_file, MapError, OCC_FREE_PX, OCC_OCCUPIED_PX,
    OCC_UNKNOWN_PX)
from dialoc_ros.ros import conversions
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import Header


def _grid_msg(values: np.ndarray, resolution=0.5, origin=(2.0, 3.0), yaw=0.0) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.info.height, msg.info.width = values.shape
    msg.info.resolution = resolution
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = math.sin(yaw / 2), \
        math.cos(yaw / 2)
    msg.data = array.array('b', values.astype(np.int8).tobytes())
    return msg


def test_occupancy_grid_flips_vertically():
    """Check grid row 0 (at the origin, bottom) becomes the image's last row."""
    values = np.zeros((3, 4), np.int8)
    values[0, 0] = 100                      # bottom-left cell
    values[2, 3] = -1                       # top-right cell
    grid = conversions.grid_from_occupancy(_grid_msg(values))
    assert grid.rgb.shape == (3, 4, 3)
    assert grid.rgb[2, 0, 0] == OCC_OCCUPIED_PX and grid.rgb[0, 3, 0] == OCC_UNKNOWN_PX
    assert grid.rgb[1, 1, 0] == OCC_FREE_PX
    assert grid.free[1, 1] and not grid.free[2, 0] and not grid.free[0, 3]


def test_pixel_metre_geometry_and_round_trip():
    """Check x = ox + col * r, y = oy + (rows - row) * r, rotated by the origin's yaw."""
    grid = conversions.grid_from_occupancy(_grid_msg(np.zeros((10, 20), np.int8)))
    assert grid.pixels_to_metres(np.array([0]), np.array([10])).tolist() == [[2.0, 3.0]]
    assert grid.pixels_to_metres(np.array([4]), np.array([0])).tolist() == [[4.0, 8.0]]
    turned = conversions.grid_from_occupancy(_grid_msg(np.zeros((10, 20), np.int8),
                                                       yaw=math.pi / 2))
    x, y = turned.pixels_to_metres(np.array([2]), np.array([10]))[0]
    assert (x, y) == pytest.approx((2.0, 4.0))
    rng = np.random.default_rng(0)
    px = rng.uniform(0, 10, size=(50, 2))
    for g in (grid, turned):
        back = g.metres_to_pixels(g.pixels_to_metres(px[:, 0], px[:, 1]))
        assert np.allclose(back, px)


@pytest.mark.parametrize('change, message', [
    (lambda m: setattr(m, 'data', array.array('b', [0] * 5)), 'data has 5 cells'),
    (lambda m: setattr(m.info, 'width', 0), 'is empty'),
    (lambda m: setattr(m, 'data', array.array('b', [0] * 11 + [101])), 'outside -1..100'),
    (lambda m: setattr(m.info, 'resolution', 0.0), 'resolution must be a positive'),
])
def test_bad_grids_are_refused(change, message):
    """Check size, value and resolution errors name the input and the problem."""
    msg = _grid_msg(np.zeros((3, 4), np.int8))
    change(msg)
    with pytest.raises(MapError, match=message):
        conversions.grid_from_occupancy(msg, source='map')


ENCODINGS = [('rgb8', 3), ('bgr8', 3), ('rgba8', 4), ('bgra8', 4), ('mono8', 1)]


@pytest.mark.parametrize('encoding, channels', ENCODINGS)
def test_image_encodings_with_row_padding(encoding, channels):
    """Check each supported encoding decodes to RGB with the step's padding skipped."""
    rows, cols, step = 5, 7, 7 * channels + 3
    buf = np.full((rows, step), 9, np.uint8)
    pixel = {'rgb8': [10, 20, 30], 'bgr8': [30, 20, 10], 'rgba8': [10, 20, 30, 255],
             'bgra8': [30, 20, 10, 255], 'mono8': [40]}[encoding]
    for c in range(cols):
        buf[:, c * channels:(c + 1) * channels] = pixel
    msg = Image(height=rows, width=cols, encoding=encoding, step=step, data=buf.tobytes())
    grid = conversions.grid_from_image(msg, 0.1, [0.0, 0.0, 0.0])
    expected = [40, 40, 40] if encoding == 'mono8' else [10, 20, 30]
    assert grid.rgb.shape == (rows, cols, 3) and (grid.rgb == expected).all()


def test_bad_images_are_refused():
    """Check unsupported encodings, short data and small steps fail clearly."""
    with pytest.raises(MapError, match='unsupported encoding'):
        conversions.image_to_array(Image(height=2, width=2, encoding='yuv422', step=4,
                                         data=[0] * 8))
    with pytest.raises(MapError, match='data has 6 bytes'):
        conversions.image_to_array(Image(height=2, width=2, encoding='rgb8', step=6,
                                         data=[0] * 6))
    with pytest.raises(MapError, match='step 3 is smaller'):
        conversions.image_to_array(Image(height=2, width=2, encoding='rgb8', step=3,
                                         data=[0] * 12))
    with pytest.raises(MapError, match=r'\[x, y, yaw\]'):
        conversions.grid_from_image(Image(height=2, width=2, encoding='mono8', step=2,
                                          data=[0] * 4), 0.1, [0.0])


def test_outputs_round_trip():
    """Check the heatmap, belief grid, overlay and pose messages carry the right values."""
    grid = conversions.grid_from_occupancy(_grid_msg(np.zeros((4, 6), np.int8)))
    heat = np.zeros((4, 6), np.float32)
    heat[0, 5] = 1.0                         # top-right pixel
    heat[3, 0] = 0.5                         # bottom-left pixel
    header = Header(frame_id='map')
    image = conversions.heatmap_image(header, heat)
    assert image.encoding == '32FC1' and image.step == 24
    assert np.array_equal(np.frombuffer(bytes(image.data), np.float32).reshape(4, 6), heat)
    belief = conversions.belief_grid(header, heat, grid)
    values = np.frombuffer(belief.data, np.int8).reshape(4, 6)
    assert values[3, 5] == 98 and values[0, 0] == round(1 + 0.5 * 97) and values[1, 1] == 0
    assert (belief.info.width, belief.info.height) == (6, 4)
    overlay = conversions.overlay_image(header, grid.rgb, heat)
    assert (overlay.width, overlay.height, overlay.encoding) == (6, 4, 'rgb8')
    cov = conversions.pose_with_covariance(header, (1.0, 2.0),
                                           np.array([[np.nan, 0.0], [0.0, 2.0]]))
    c = np.array(cov.pose.covariance).reshape(6, 6)
    assert np.isfinite(c).all() and c[1, 1] == 2.0 and c[5, 5] == pytest.approx(math.pi ** 2 / 3)
    assert cov.pose.pose.orientation.w == 1.0


def test_large_grid_conversion():
    """Check a 1536 x 1504 grid (the largest shared map's size) converts exactly."""
    rng = np.random.default_rng(1)
    values = rng.choice(np.array([-1, 0, 100], np.int8), size=(1504, 1536))
    grid = conversions.grid_from_occupancy(_grid_msg(values, resolution=0.02))
    assert grid.rgb.shape == (1504, 1536, 3)
    assert np.array_equal(grid.rgb[::-1, :, 0] == OCC_OCCUPIED_PX, values == 100)


def test_map_server_yaml_and_images(tmp_path):
    """Check map_server YAML semantics (negate, thresholds) and image maps with a resolution."""
    from PIL import Image as PILImage

    grey = np.full((10, 20), 254, np.uint8)
    grey[0, :] = 0
    grey[5, 5] = 205
    PILImage.fromarray(grey).save(tmp_path / 'm.pgm')
    (tmp_path / 'm.yaml').write_text('image: m.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n'
                                     'negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n')
    grid = load_map_file(tmp_path / 'm.yaml')
    assert grid.resolution_m == 0.1 and grid.origin == (1.0, 2.0, 0.0)
    assert grid.free[3, 3] and not grid.free[0, 3] and not grid.free[5, 5]
    with pytest.raises(MapError, match='needs --resolution'):
        load_map_file(tmp_path / 'm.pgm')
    assert load_map_file(tmp_path / 'm.pgm', 0.05).resolution_m == 0.05
    (tmp_path / 'bad.yaml').write_text('image: nowhere.pgm\nresolution: 0.1\n')
    with pytest.raises(MapError, match='cannot read its image'):
        load_map_file(tmp_path / 'bad.yaml')
    with pytest.raises(MapError, match='needs image and resolution'):
        (tmp_path / 'x.yaml').write_text('foo: 1\n')
        load_map_file(tmp_path / 'x.yaml')


def test_grid_waypoints_are_free_cells():
    """Check derived waypoints sit on free cells, spacing apart."""
    values = np.full((40, 40), 100, np.int8)
    values[10:30, 10:30] = 0
    grid = from_occupancy(values.ravel(), 40, 40, 0.1, (0.0, 0.0, 0.0))
    xy = grid.grid_waypoints(0.5)
    px = grid.metres_to_pixels(xy).astype(int)
    assert len(xy) and grid.free[px[:, 1], px[:, 0]].all()
    assert isinstance(from_image(np.zeros((4, 4, 4), np.uint8), 0.1), GridMap)


def test_occupancy_grid_round_trips_through_the_reader():
    """Check occupancy_grid writes what grid_from_occupancy reads back: rows, origin, yaw."""
    values = np.zeros((3, 4), np.int8)
    values[0, :] = 100                                # the top row occupied
    values[2, 1] = -1
    msg = conversions.occupancy_grid(Header(frame_id='map'), values, 0.1, (1.0, -2.0, math.pi / 2))
    assert (msg.info.width, msg.info.height) == (4, 3)
    assert list(msg.data[:4]) == [0, -1, 0, 0]        # the message starts at the bottom row
    grid = conversions.grid_from_occupancy(msg)
    assert grid.origin == pytest.approx((1.0, -2.0, math.pi / 2))
    assert (grid.rgb[0, :, 0] == 0).all() and grid.rgb[2, 1, 0] == 205


def test_belief_grid_reads_back_within_one_level():
    """Check heatmap_from_belief_grid inverts belief_grid to within its 1/97 quantisation."""
    grid = from_occupancy(np.zeros(12, np.int8), 4, 3, 0.1, (0.0, 0.0, 0.0))
    heat = np.linspace(0.0, 1.0, 12, dtype=np.float32).reshape(3, 4)
    back = conversions.heatmap_from_belief_grid(
        conversions.belief_grid(Header(frame_id='map'), heat, grid))
    kept = heat >= 0.01
    assert np.abs(back[kept] - heat[kept]).max() <= 0.5 / 97 + 1e-6
    assert (back[~kept] == 0).all()


def test_overlay_is_scaled_to_the_display_size_and_matches_full_size():
    """Check display_rgb caps the longest side, and the scaled overlay is the full one scaled."""
    rgb = np.full((300, 500, 3), 128, np.uint8)
    rgb[::10] = 0                                    # walls every 10 rows
    assert conversions.display_rgb(rgb, 0) is rgb and conversions.display_rgb(rgb, 500) is rgb
    small = conversions.display_rgb(rgb, 100)
    assert small.shape == (60, 100, 3) and small.dtype == np.uint8
    rows, cols = np.mgrid[0:300, 0:500]
    heat = np.exp(-((rows - 150) ** 2 + (cols - 250) ** 2) / 5000.0).astype(np.float32)
    header = Header(frame_id='map')
    full = conversions.overlay_image(header, rgb, heat)
    scaled = conversions.overlay_image(header, small, heat)
    assert (full.width, full.height, scaled.width, scaled.height) == (500, 300, 100, 60)
    full_px = np.frombuffer(bytes(full.data), np.uint8).reshape(300, 500, 3)
    scaled_px = np.frombuffer(bytes(scaled.data), np.uint8).reshape(60, 100, 3)
    # The belief's colour dominates the centre, the map the corners, at either size.
    assert np.abs(scaled_px[30, 50].astype(int) - full_px[155, 250]).max() <= 30
    assert np.abs(scaled_px[30, 50].astype(int) - small[30, 50]).max() > 60
    assert np.abs(scaled_px[0, 0].astype(int) - small[0, 0]).max() <= 2


@pytest.mark.parametrize('frame', ['map', 'm', 'building_7/floor_2'])
@pytest.mark.parametrize('shape', [(3, 5), (4, 4), (31, 17)])
def test_serialized_outputs_are_the_messages(frame, shape):
    """Check the one-copy CDR bytes of each map-sized output deserialize to its message."""
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(shape[0])
    heat = rng.random(shape, dtype=np.float32)
    heat[0, 0], heat[-1, -1] = 0.0, 1.0
    grid = from_occupancy(np.zeros(shape[0] * shape[1], np.int8), shape[1], shape[0], 0.05,
                          (1.5, -2.0, 0.3))
    header = Header(frame_id=frame)
    header.stamp.sec, header.stamp.nanosec = 17, 5
    for parts, build, kind in (
            (conversions.heatmap_parts(header, heat), conversions.heatmap_image(header, heat),
             Image),
            (conversions.overlay_parts(header, grid.rgb, heat),
             conversions.overlay_image(header, grid.rgb, heat), Image),
            (conversions.belief_grid_parts(header, heat, grid),
             conversions.belief_grid(header, heat, grid), OccupancyGrid)):
        data = conversions.serialized(parts)
        assert isinstance(data, bytes)
        # Both read back (a message holds a float32 field as the double it was given).
        assert deserialize_message(data, kind) == deserialize_message(serialize_message(build),
                                                                      kind)


def test_belief_values_are_the_scaled_belief():
    """Check the lookup route gives round(1 + 97 h), capped at 98, and 0 below negligible."""
    rng = np.random.default_rng(3)
    heat = np.concatenate([rng.random(5000, dtype=np.float32) * 0.03,
                           rng.random(5000, dtype=np.float32), np.float32([0, 1, 1.2])])
    for negligible in (0.01, 0.05, 0.001):
        expected = np.minimum(np.rint(1.0 + 97.0 * heat.astype(np.float64)), 98)
        expected[heat < negligible] = 0
        got = conversions.belief_values(heat[None], negligible)[0]
        assert got.dtype == np.uint8
        assert np.abs(got.astype(int) - expected).max() <= 1          # round-half ties
        assert np.array_equal(got == 0, heat < negligible)
