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
The node's heap: map-sized arrays freed after a turn are kept for the next one.

Every turn on a large map makes and frees the same megabyte arrays: the belief on the map's
pixel grid, the belief grid's values, the overlay and the serialised messages (about 15 MB on a
1536 x 1504 map). glibc serves blocks that large with ``mmap`` and gives them back to the kernel
when they are freed, or trims the top of the heap, so the next turn page-faults its way through
fresh memory: on that map this took 22 to 25 ms a turn where the same work on reused memory
took 9 ms. :func:`keep_freed_memory` raises glibc's mmap and trim thresholds so that those
blocks come from the heap and stay there between turns (the node's resident memory grows by
about one turn's worth of arrays).
"""

from __future__ import annotations

import ctypes
import os
from typing import Any, Mapping

# mallopt parameters (malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
# glibc caps the mmap threshold at 32 MB on 64-bit hosts; a freed heap top up to 128 MB stays.
MMAP_THRESHOLD_BYTES = 32 << 20
TRIM_THRESHOLD_BYTES = 128 << 20
# Either set means the user chose these thresholds: they are left as they are (also when
# GLIBC_TUNABLES names glibc.malloc.mmap_threshold or glibc.malloc.trim_threshold).
USER_SETTINGS = ('MALLOC_MMAP_THRESHOLD_', 'MALLOC_TRIM_THRESHOLD_')


def _glibc() -> Any | None:
    """Return glibc as a ctypes library, or None on another C library."""
    try:
        # The process's own symbols: the C library it runs on, with no library search (which
        # for 'c' would start an ldconfig subprocess at every node start-up).
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version.restype = ctypes.c_char_p
        libc.gnu_get_libc_version()
    except (OSError, AttributeError):
        return None
    return libc


def keep_freed_memory(environ: Mapping[str, str] | None = None, libc: Any | None = None) -> bool:
    """
    Keep large freed blocks in the heap for reuse (glibc only); return whether it was set.

    Nothing changes when the C library is not glibc or the user set one of
    :data:`USER_SETTINGS` (or those tunables). ``libc`` stands in for glibc (tests).
    """
    env = os.environ if environ is None else environ
    tunables = env.get('GLIBC_TUNABLES', '')
    if any(env.get(name) for name in USER_SETTINGS) or any(
            f'glibc.malloc.{name}' in tunables for name in ('mmap_threshold', 'trim_threshold')):
        return False
    libc = _glibc() if libc is None else libc
    if libc is None:
        return False
    return bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def give_back_freed_memory(libc: Any | None = None) -> bool:
    """
    Return the heap's wholly free pages to the kernel now (glibc's ``malloc_trim``).

    For the node's one-off work, whose freed memory no turn reuses: the model's and text
    encoder's load (the fp32 weights the int8 projections are made from, about 40 MB kept)
    and a new map's intake (its parse, room crops and readers). Freed blocks a turn will ask
    for again are kept as :func:`keep_freed_memory` says: trimming touches only pages free at
    the call.
    Returns whether glibc did it (False on another C library).
    """
    libc = _glibc() if libc is None else libc
    if libc is None or not hasattr(libc, 'malloc_trim'):
        return False
    libc.malloc_trim(0)
    return True
