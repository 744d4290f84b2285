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

"""The node's heap setting: large freed blocks stay for the next turn, unless the user chose."""

import os
import subprocess
import sys

from dialoc_ros.ros import memory
import pytest


class FakeLibc:
    """Records mallopt and malloc_trim calls; answers as glibc does (1 when accepted)."""

    def __init__(self):
        self.calls = []

    def mallopt(self, param, value):
        self.calls.append((param, value))
        return 1

    def malloc_trim(self, pad):
        self.calls.append(('trim', pad))
        return 1


def test_thresholds_are_set_unless_the_user_chose_them():
    """Check both thresholds are raised, and nothing is touched over a user's setting."""
    libc = FakeLibc()
    assert memory.keep_freed_memory({}, libc)
    assert libc.calls == [(memory.M_MMAP_THRESHOLD, 32 << 20),
                          (memory.M_TRIM_THRESHOLD, 128 << 20)]
    for env in ({'MALLOC_MMAP_THRESHOLD_': '65536'}, {'MALLOC_TRIM_THRESHOLD_': '0'},
                {'GLIBC_TUNABLES': 'glibc.malloc.trim_threshold=0'}):
        libc = FakeLibc()
        assert not memory.keep_freed_memory(env, libc) and libc.calls == []
    libc = FakeLibc()                          # other tunables are not a choice of these
    assert memory.keep_freed_memory({'GLIBC_TUNABLES': 'glibc.malloc.check=0'}, libc)
    assert len(libc.calls) == 2


# Frees a 9 MB array (a 1536 x 1504 float32 belief) and prints the heap's free bytes.
PROBE = """
import ctypes, sys
import numpy as np
from dialoc_ros.ros import memory
if sys.argv[1] == 'on':
    assert memory.keep_freed_memory({})
class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ('arena', 'ordblks', 'smblks', 'hblks', 'hblkhd',
                'usmblks', 'fsmblks', 'uordblks', 'fordblks', 'keepcost')]
libc = ctypes.CDLL('libc.so.6')
libc.mallinfo2.restype = Info
a = np.ones((1504, 1536), np.float32)
del a
print(libc.mallinfo2().fordblks)
"""


@pytest.mark.skipif(memory._glibc() is None or not sys.platform.startswith('linux'),
                    reason='glibc only')
def test_a_freed_map_sized_array_stays_in_the_heap():
    """Check a freed 9 MB block is kept for reuse with the setting and given back without it."""
    env = {k: v for k, v in os.environ.items()
           if k not in memory.USER_SETTINGS and k != 'GLIBC_TUNABLES'}

    def free_bytes(mode: str) -> int:
        out = subprocess.run([sys.executable, '-c', PROBE, mode], env=env, check=True,
                             capture_output=True, text=True, timeout=120)
        return int(out.stdout.split()[-1])

    size = 1504 * 1536 * 4
    assert free_bytes('on') >= size
    assert free_bytes('off') < size


def test_freed_pages_are_given_back_when_asked():
    """Check give_back_freed_memory trims every free page, and says so only on glibc."""
    libc = FakeLibc()
    assert memory.give_back_freed_memory(libc) and libc.calls == [('trim', 0)]
    assert not memory.give_back_freed_memory(object())      # a C library without it


# Frees a 24 MB array (under the 32 MB mmap threshold) with the node's setting, then asks for
# its pages back; prints the resident MB at each step.
GIVE_BACK = """
import numpy as np
from dialoc_ros.ros import memory
def rss():
    for line in open('/proc/self/status'):
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) // 1024
assert memory.keep_freed_memory({})
a = np.ones((24, 1 << 18), np.float32)
high = rss()
del a
kept = rss()
assert memory.give_back_freed_memory()
print(high, kept, rss())
"""


@pytest.mark.skipif(memory._glibc() is None or not sys.platform.startswith('linux'),
                    reason='glibc only')
def test_kept_memory_leaves_the_process_when_given_back():
    """Check a freed 24 MB block stays resident under the setting until it is given back."""
    env = {k: v for k, v in os.environ.items()
           if k not in memory.USER_SETTINGS and k != 'GLIBC_TUNABLES'}
    out = subprocess.run([sys.executable, '-c', GIVE_BACK], env=env, check=True,
                         capture_output=True, text=True, timeout=120)
    high, kept, after = (int(v) for v in out.stdout.split()[-3:])
    assert kept > high - 4 and after < kept - 16
