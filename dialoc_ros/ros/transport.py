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
The node's Fast DDS transport profile: large outputs by shared memory, lost fragments resent fast.

A turn's outputs on a map_server map are megabytes. With Fast DDS's built-in transports they
cross UDP loopback in fragments, some are dropped, and a reliable writer resends them only at
its next heartbeat (3 s), so a subscriber gets the turn seconds late. ``fastdds_profile.xml``
says why and what in full; :func:`use_packaged_profile` applies it before ``rclpy.init``.
"""

from __future__ import annotations

from importlib import resources
import os
from typing import MutableMapping

# Any of these set means the user chose the DDS set-up: it is left as it is.
USER_SETTINGS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_BUILTIN_TRANSPORTS')
FAST_DDS = ('', 'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')   # '' is Jazzy's default


def profile_path() -> str:
    """Return the path of the packaged profile (``config/fastdds_profile.xml`` links to it)."""
    return str(resources.files('dialoc_ros.ros') / 'fastdds_profile.xml')


def use_packaged_profile(environ: MutableMapping[str, str] | None = None) -> str | None:
    """
    Point Fast DDS at the packaged profile unless the user chose a DDS set-up.

    Returns the profile's path when it was applied, None when the RMW is not Fast DDS or one of
    :data:`USER_SETTINGS` is set. Must run before ``rclpy.init`` (the participant reads it).
    """
    env = os.environ if environ is None else environ
    if env.get('RMW_IMPLEMENTATION', '') not in FAST_DDS:
        return None
    if any(env.get(name) for name in USER_SETTINGS):
        return None
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile_path()
    return env['FASTRTPS_DEFAULT_PROFILES_FILE']
