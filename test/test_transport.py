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

"""The node's Fast DDS profile: applied unless the user chose, sized for large maps, used."""

import os
from pathlib import Path
import tempfile
import xml.etree.ElementTree as ET

from dialoc_ros.ros import transport
from dialoc_ros.ros.harness import Driver, NodeProcessError, start_node, stop_node
import pytest

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
DOMAIN = 40 + (os.getpid() + 75) % 150


def test_profile_applies_only_where_the_user_chose_nothing():
    """Check the profile is set for Fast DDS with nothing chosen, and never over a choice."""
    env = {}
    assert transport.use_packaged_profile(env) == transport.profile_path()
    assert env == {'FASTRTPS_DEFAULT_PROFILES_FILE': transport.profile_path()}
    for name in transport.USER_SETTINGS:
        env = {name: '/etc/mine.xml' if 'FILE' in name else 'UDPv4'}
        assert transport.use_packaged_profile(env) is None and len(env) == 1
    env = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert transport.use_packaged_profile(env) is None and len(env) == 1
    env = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    assert transport.use_packaged_profile(env) == transport.profile_path()


def test_profile_holds_a_large_maps_outputs_and_resends_fast():
    """Check the shared-memory segment holds 3 turns of a 1536 x 1504 map, heartbeat < 3 s."""
    root = ET.parse(transport.profile_path()).getroot()
    kinds = {d.find(f'{NS}transport_id').text: d.find(f'{NS}type').text
             for d in root.iter(f'{NS}transport_descriptor')}
    assert sorted(kinds.values()) == ['SHM', 'UDPv4']
    segment = int(root.find(f'.//{NS}segment_size').text)
    cells = 1536 * 1504
    per_turn = cells * 4 + cells * 3 + cells        # 32FC1 heatmap, rgb8 overlay, belief grid
    assert segment >= 3 * per_turn
    used = [t.text for t in root.iter(f'{NS}transport_id') if t.text in kinds]
    assert set(used) == set(kinds)                  # the participant uses both
    assert root.find(f'.//{NS}useBuiltinTransports').text == 'false'
    period = root.find(f'.//{NS}heartbeatPeriod')
    seconds = int(period.find(f'{NS}sec').text) + int(period.find(f'{NS}nanosec').text) / 1e9
    assert 0 < seconds < 3.0                        # Fast DDS's default is 3 s


@pytest.mark.parametrize('user_profile', [False, True])
def test_the_node_process_says_which_profile_it_uses(tiny_checkpoint, user_profile,
                                                     monkeypatch):
    """Check the node logs the packaged profile, and leaves a user's own profile alone."""
    if user_profile:
        mine = Path(tempfile.mkdtemp()) / 'mine.xml'
        mine.write_bytes(Path(transport.profile_path()).read_bytes())
        monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(mine))
    else:
        for name in transport.USER_SETTINGS:
            monkeypatch.delenv(name, raising=False)
    monkeypatch.delenv('RMW_IMPLEMENTATION', raising=False)
    driver = Driver(DOMAIN, '/transport')
    with tempfile.TemporaryFile('w+') as log:
        proc = start_node(str(tiny_checkpoint), DOMAIN, '/transport', log)
        try:
            driver.wait_for_node(proc, 60.0)
        except NodeProcessError:
            log.seek(0)
            raise AssertionError(log.read()[-2000:])
        finally:
            driver.close()
            stop_node(proc)
        log.seek(0)
        text = log.read()
    said = f'Fast DDS profile {transport.profile_path()}' in text
    assert said != user_profile, text[-2000:]
