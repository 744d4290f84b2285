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
The ``localizer`` node: DiaLoc-e on a robot, one state update per dialog turn.

Inputs ``map`` (nav_msgs/OccupancyGrid) or ``map_image`` (sensor_msgs/Image with the
``map_image.*`` parameters), optional ``waypoints`` (geometry_msgs/PoseArray) and ``dialog``
(std_msgs/String, one message per turn). After every applied turn it publishes, in the map's
frame, ``~/pose``, ``~/pose_with_covariance``, ``~/hypotheses``, ``~/heatmap``,
``~/heatmap_overlay``, ``~/belief_grid`` and ``~/confidence``, and with ``initialpose.publish``
the AMCL hand-off on ``/initialpose``; ``/diagnostics`` once a second; ``~/reset`` clears the
dialog.

With ``floors`` (a building, one map per floor: ``floors.<floor>.map_topic``, ``map_image_topic``
or ``map_file``) it keeps one belief over every floor
(:class:`dialoc_ros.localizer.floors.MultiFloorSession`): the outputs above are the picked floor's,
in that floor's frame, ``~/floor`` names it, each floor has its own ``~/<floor>/heatmap``,
``~/<floor>/belief_grid`` and ``~/<floor>/hypotheses``, and ``/initialpose`` goes out only while
the picked floor is ``amcl_floor``.

The node is a managed (lifecycle) node: configure loads the checkpoint and opens the topics,
activate starts answering, deactivate stops, cleanup frees the model. With ``lifecycle`` false
(the default) it configures and activates itself at start-up; with ``lifecycle:=true`` it waits
for a lifecycle manager (nav2's) to do so.

Callbacks only queue what arrives; one worker thread applies maps, waypoints and turns in
arrival order, so a burst of turns waits in the node's own bounded queue (``max_pending_turns``,
drops logged and counted) instead of overflowing the subscription's history. The work is in
:class:`dialoc_ros.localizer.session.LocalizerSession`; the node only translates messages.
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import Future
import contextlib
from dataclasses import dataclass, replace
import functools
import hashlib
import math
import re
import threading
import time
import types
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from dialoc_ros.data.floors import DEFAULT_FLOOR_PICK, FLOOR_PICKS
from dialoc_ros.data.scoring import DECODERS
from dialoc_ros.localizer import DEFAULT_DECODE, DEFAULT_RUNTIME, \
    DEFAULT_TEXT_PRECISION, RUNTIMES, TEXT_PRECISIONS
from dialoc_ros.localizer.asked import DialogQuestions, next_question
from dialoc_ros.localizer.choose import QuestionChooser
from dialoc_ros.localizer.floors import BuildingBelief, MultiFloorSession
from dialoc_ros.localizer.maps import GridMap, load_map_file, MapError
from dialoc_ros.localizer.session import (
    DEFAULT_CONFIDENCE_RADIUS_M, DEFAULT_SEPARATION_M, LocalizerSession, TurnError)
from dialoc_ros.model.checkpoint import CheckpointError
from dialoc_ros.ros import conversions, memory, transport
from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import Float32, Header, String
from std_srvs.srv import Trigger

NODE_NAME = 'dialoc_localizer'
MAP_SOURCES = ('auto', 'grid', 'image')
DEVICES = 'cpu, cuda, cuda:N, auto'
# Every output keeps this many samples: a turn's sample must not be overwritten before it was
# sent, also when queued turns are answered back to back. Late joiners of the transient_local
# ones get up to this many, newest last.
OUTPUT_DEPTH = 10
# An operator's screen: a larger map's overlay is scaled down to this (the heatmap is not).
DEFAULT_OVERLAY_MAX_SIDE = 1024
# Bank answers per slice of the question chooser's idle-time reading: a turn waits for one slice
# at most (about 50 ms on a 1536 x 1504 map, where 64 took about 230; the whole reading is no
# slower: 1.3-1.7 s against 2.1 s; answer model within 1e-7 of 64's, the same suggestions on
# the three shared maps).
CHOOSER_SLICE = 16
INITIALPOSE_TOPIC = '/initialpose'
INITIALPOSE_DEPTH = 10                     # what nav2 AMCL's subscription keeps


class StartupError(RuntimeError):
    """A start-up value is unusable; the message names the parameter and what is allowed."""


def latched_qos(transient_local: bool = True) -> QoSProfile:
    """Reliable, depth 1, transient_local (late joiners get the last message) or volatile."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                      else DurabilityPolicy.VOLATILE)


def output_qos(transient_local: bool = True) -> QoSProfile:
    """Return the outputs' QoS: reliable, ``OUTPUT_DEPTH`` deep, transient_local or volatile."""
    qos = latched_qos(transient_local)
    qos.depth = OUTPUT_DEPTH
    return qos


def _described(description: str, read_only: bool = False, **ranges: Any) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if 'float_range' in ranges:
        lo, hi = ranges['float_range']
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if 'int_range' in ranges:
        lo, hi = ranges['int_range']
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


# name: (default, description, read-only, ranges); config/localizer.yaml lists them all.
PARAMETERS: dict[str, tuple[Any, str, bool, dict[str, Any]]] = {
    'lifecycle': (False, 'run as a managed node: wait for configure and activate', True, {}),
    'checkpoint': ('default', 'DiaLoc checkpoint file; "default" is the one bundled with the '
                   'package', True, {}),
    'device': ('cpu', f'torch device: {DEVICES}', True, {}),
    'text_precision': (DEFAULT_TEXT_PRECISION, 'text encoder: fp32 or int8 (its attention and '
                       'first feed-forward projection quantised; CPU only)', True, {}),
    'runtime': (DEFAULT_RUNTIME, 'what runs a turn: auto (ONNX Runtime where installed, for '
                "the model's step and the int8 text pass), onnxruntime or torch", True, {}),
    'frame_id': ('map', "frame of the outputs when the map's header has none", False, {}),
    'top_k': (5, 'number of distinct waypoint hypotheses', False, {'int_range': (1, 100)}),
    'waypoint_spacing': (2.0, 'metres between grid waypoints when no waypoints topic is given',
                         False, {'float_range': (0.1, 50.0)}),
    'hypothesis_separation': (DEFAULT_SEPARATION_M, 'minimum distance (m) between two '
                              'hypotheses (default the acc5 radius)', False,
                              {'float_range': (0.0, 50.0)}),
    'map_source': ('auto', 'which map input to use: auto, grid or image', True, {}),
    'map_transient_local': (True, 'subscribe to map and map_image as transient_local (else '
                            'volatile)', True, {}),
    'map_image.resolution': (0.05, 'metres per pixel of map_image', False,
                             {'float_range': (1e-4, 100.0)}),
    'map_image.origin': ([0.0, 0.0, 0.0], '[x, y, yaw] of the bottom-left pixel of map_image '
                         'in the map frame', False, {}),
    'max_pending_turns': (1000, 'turns kept waiting (for a map, its waypoints, or the turn '
                          'being computed); past it the oldest is dropped, logged and counted',
                          False, {'int_range': (1, 100000)}),
    'waypoints_wait_s': (1.0, 'after a new map, how long turns wait for its waypoints when a '
                         'waypoints publisher exists (then grid waypoints)', False,
                         {'float_range': (0.0, 60.0)}),
    'decode': (DEFAULT_DECODE, f'belief to pose: {", ".join(DECODERS)}', False, {}),
    'free_space_only': (True, 'restrict the belief to free space (free grid cells, the floor '
                        "plan's floor) before the pose is taken", False, {}),
    'confidence_radius': (DEFAULT_CONFIDENCE_RADIUS_M, 'metres around the pose whose belief '
                          'mass is the confidence', False, {'float_range': (0.1, 100.0)}),
    'overlay_max_side': (DEFAULT_OVERLAY_MAX_SIDE, 'longest side (px) of ~/heatmap_overlay: a '
                         "larger map's overlay is scaled down to it (0: the map's size; "
                         "~/heatmap stays on the map's pixel grid)", False,
                         {'int_range': (0, 100000)}),
    'initialpose.publish': (False, 'hand the pose to AMCL on /initialpose once confident',
                            False, {}),
    'initialpose.min_confidence': (0.5, 'confidence at which the pose is handed to AMCL',
                                   False, {'float_range': (0.0, 1.0)}),
    'initialpose.min_move': (2.0, 'metres the pose must move before it is handed over again',
                             False, {'float_range': (0.0, 1000.0)}),
}
CHOICES = {'map_source': MAP_SOURCES, 'decode': DECODERS, 'text_precision': TEXT_PRECISIONS,
           'runtime': RUNTIMES}
_TYPE_NAMES = {bool: 'true or false', int: 'an integer', float: 'a number', str: 'a string',
               list: 'a list of 3 numbers'}


def parameter_problem(name: str, value: Any) -> str | None:
    """Say what is wrong with ``value`` for parameter ``name`` (None if it is allowed)."""
    if name in CHOICES and value not in CHOICES[name]:
        return f'{name}: {value!r} is not one of {", ".join(CHOICES[name])}'
    if name == 'device' and not re.fullmatch(r'cpu|auto|cuda(:\d+)?', str(value)):
        return f'device: {value!r} is not one of {DEVICES}'
    if name == 'frame_id' and not str(value).strip():
        return "frame_id: empty; give the outputs' frame, e.g. map"
    if name == 'map_image.origin':
        v = list(value or [])
        if len(v) != 3 or not all(math.isfinite(float(x)) for x in v):
            return f'map_image.origin: {v} is not [x, y, yaw] (3 finite numbers)'
    return None


def _allowed(name: str) -> str:
    default, _, _, ranges = PARAMETERS[name]
    if 'int_range' in ranges or 'float_range' in ranges:
        lo, hi = ranges.get('int_range') or ranges['float_range']
        return f'{_TYPE_NAMES[type(default)]} from {lo} to {hi}'
    if name in CHOICES:
        return f'one of {", ".join(CHOICES[name])}'
    return _TYPE_NAMES[type(default)]


# -- floors: one map per floor of a building (empty ``floors``: the one-map node) -------------

# A floor's name is a topic name token: it names ~/<floor>/heatmap and the floor's parameters.
FLOOR_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*\Z')
# floors.<name>.<key>: (default, description); '{floor}' in a default is the floor's name.
FLOOR_PARAMETERS: dict[str, tuple[Any, str]] = {
    'map_topic': ('floors/{floor}/map', "the floor's nav_msgs/OccupancyGrid topic"),
    'map_image_topic': ('', 'a sensor_msgs/Image floor plan topic instead of map_topic '
                        '(with resolution and origin)'),
    'map_file': ('', 'a map_server YAML or an image file (with resolution and origin) read at '
                 'start-up instead of a topic'),
    'resolution': (0.05, 'metres per pixel of map_image_topic or an image map_file'),
    'origin': ([0.0, 0.0, 0.0], '[x, y, yaw] of the bottom-left pixel of map_image_topic or '
               'an image map_file'),
    'frame': ('', "the floor's frame ('': the map's header frame, else frame_id)"),
    'waypoints_topic': ('floors/{floor}/waypoints', "the floor's geometry_msgs/PoseArray "
                        'waypoints topic'),
    'level': (-1000, "the floor's level for floor words (0 the ground floor, -1 a basement; "
              '-1000: its place in floors)'),
}
AMCL_FLOOR = 'amcl_floor'
FLOOR_PICK = 'floor_pick'
FLOOR_NOTE = 'floors: expected a list of floor names, lowest first, e.g. [ground, first]'


@dataclass(frozen=True)
class FloorSpec:
    """One floor's inputs and frame, from its ``floors.<name>.*`` parameters."""

    name: str
    map_topic: str
    map_image_topic: str
    map_file: str
    resolution: float
    origin: tuple[float, float, float]
    frame: str
    waypoints_topic: str
    level: int


class LocalizerNode(LifecycleNode):
    """Dialog-based localization on a map; takes ``**kwargs`` of rclpy.node.Node."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._start()
        except BaseException:
            # A node that fails to start (a bad value, a signal while the checkpoint loads) is
            # destroyed here: left to the interpreter's exit, after the context has shut down,
            # rclpy can crash destroying its handles (a segfault instead of exit 1).
            with contextlib.suppress(Exception):
                self._teardown()
            with contextlib.suppress(Exception):
                LifecycleNode.destroy_node(self)
            raise

    def _start(self) -> None:
        """Declare the parameters and state; configure and activate unless ``lifecycle``."""
        for name, (default, description, read_only, ranges) in PARAMETERS.items():
            try:
                value = self.declare_parameter(
                    name, default, _described(description, read_only, **ranges)).value
            except (InvalidParameterValueException, InvalidParameterTypeException):
                raise StartupError(f'{name}: expected {_allowed(name)}') from None
            problem = parameter_problem(name, value)
            if problem:
                raise StartupError(problem)
        self.floor_specs = self._declare_floors()
        self.floors: MultiFloorSession | None = None
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.session: LocalizerSession | None = None
        self.startup_error: StartupError | None = None
        self.map_frame = ''
        self.maps_received = 0             # every map message, used or not (for replay)
        self.waypoints_received = 0
        self._active = False
        self._warned: set[str] = set()
        self._entities: list[Any] = []
        self._worker: threading.Thread | None = None
        self._cv = threading.Condition()
        self._events: deque[tuple] = deque()          # ('map'|'waypoints'|'turn'|'reset', ...)
        self._stopping = False
        self._clear_counters()
        if not self.get_parameter('lifecycle').value:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise self.startup_error or StartupError('configure failed')
            self.trigger_activate()

    def _clear_counters(self) -> None:
        self._map_digest = ''
        self._waypoints_msg: PoseArray | None = None
        self._waypoints_used = False       # a turn was answered on these waypoints
        self._waypoints_dropped = (0, 0)   # (dropped, given), not yet reported
        self._hold_until: float | None = None    # turns wait for the new map's waypoints
        self._handoff_xy: tuple[float, float] | None = None
        self._last_latency_s = 0.0
        self._last_confidence = float('nan')
        self._last_free_mass = float('nan')
        self._last_heard: list[str] = []         # the fact filter's reading of the last turn
        self._turns_applied = 0
        self._turns_ignored = 0
        self._turns_dropped = 0
        self._initialposes = 0

    def _declare_floors(self) -> dict[str, FloorSpec]:
        """Declare ``floors`` and, when it names floors, theirs and ``amcl_floor``."""
        try:
            names = self.declare_parameter('floors', Parameter.Type.STRING_ARRAY, _described(
                'floor names, lowest first, one map each (unset or []: the one map of map or '
                'map_image)', read_only=True)).value
        except (InvalidParameterValueException, InvalidParameterTypeException):
            raise StartupError(FLOOR_NOTE) from None
        names = [str(n) for n in names or []]
        given = sorted(k for k in getattr(self, '_parameter_overrides', {})
                       if k.startswith('floors.') or k in (AMCL_FLOOR, FLOOR_PICK))
        if not names:
            if given:
                raise StartupError(f'{given[0]}: given without floors; list the floors first, '
                                   'e.g. floors: [ground, first]')
            return {}
        for name in names:
            if not FLOOR_NAME.match(name):
                raise StartupError(f'floors: {name!r} is not a floor name (a letter, then '
                                   'letters, digits or _: it names the topics ~/<floor>/...)')
        if len(set(names)) != len(names):
            raise StartupError(f'floors: {names} names a floor twice')
        for key in given:
            parts = key.split('.')
            if key in (AMCL_FLOOR, FLOOR_PICK):
                continue
            if len(parts) < 3 or parts[1] not in names:
                raise StartupError(f'{key}: {parts[1]!r} is not one of the floors '
                                   f'({", ".join(names)})')
            if len(parts) != 3 or parts[2] not in FLOOR_PARAMETERS:
                raise StartupError(f'{key}: unknown; a floor takes floors.{parts[1]}.'
                                   f'{{{",".join(FLOOR_PARAMETERS)}}}')
        specs = {}
        for index, name in enumerate(names):
            values: dict[str, Any] = {}
            for key, (default, description) in FLOOR_PARAMETERS.items():
                full = f'floors.{name}.{key}'
                default = index if key == 'level' else \
                    default.format(floor=name) if isinstance(default, str) else default
                ranges = {'float_range': (1e-4, 100.0)} if key == 'resolution' else {}
                try:
                    values[key] = self.declare_parameter(
                        full, default, _described(description, True, **ranges)).value
                except (InvalidParameterValueException, InvalidParameterTypeException):
                    allowed = 'a number from 0.0001 to 100.0' if ranges else \
                        _TYPE_NAMES[type(default)]
                    raise StartupError(f'{full}: expected {allowed}') from None
            origin = list(values['origin'])
            if len(origin) != 3 or not all(math.isfinite(float(v)) for v in origin):
                raise StartupError(f'floors.{name}.origin: {origin} is not [x, y, yaw] '
                                   '(3 finite numbers)')
            if values['map_file'] and values['map_image_topic']:
                raise StartupError(f'floors.{name}: give one of map_file and map_image_topic')
            for key in ('map_topic', 'waypoints_topic'):
                if not str(values[key]).strip():
                    raise StartupError(f'floors.{name}.{key}: empty; give a topic name')
            specs[name] = FloorSpec(name, values['map_topic'], values['map_image_topic'],
                                    values['map_file'], float(values['resolution']),
                                    tuple(float(v) for v in origin), values['frame'],
                                    values['waypoints_topic'], int(values['level']))
        levels = [s.level for s in specs.values()]
        if len(set(levels)) != len(levels):
            raise StartupError(f'floors.<floor>.level: the levels {levels} repeat a level')
        try:
            amcl = self.declare_parameter(AMCL_FLOOR, names[0], _described(
                'the floor whose map AMCL runs on: /initialpose goes out only while the belief '
                "picks it (set it when nav2's map is switched)")).value
        except (InvalidParameterValueException, InvalidParameterTypeException):
            raise StartupError(f'{AMCL_FLOOR}: expected a floor name, one of '
                               f'{", ".join(names)}') from None
        if amcl not in specs:
            raise StartupError(f'{AMCL_FLOOR}: {amcl!r} is not one of the floors '
                               f'({", ".join(names)})')
        try:
            self.floor_pick = self.declare_parameter(FLOOR_PICK, DEFAULT_FLOOR_PICK, _described(
                'how the floor to answer on is picked: likeliest (the largest share) or joint '
                '(the largest share times the belief within 5 m of its pose)',
                read_only=True)).value
        except (InvalidParameterValueException, InvalidParameterTypeException):
            raise StartupError(f'{FLOOR_PICK}: expected one of {", ".join(FLOOR_PICKS)}') from None
        if self.floor_pick not in FLOOR_PICKS:
            raise StartupError(f'{FLOOR_PICK}: {self.floor_pick!r} is not one of '
                               f'{", ".join(FLOOR_PICKS)}')
        return specs

    # -- lifecycle ----------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load the checkpoint, open the topics and start the worker."""
        try:
            self._configure()
        except StartupError as e:
            self.startup_error = e
            self.get_logger().error(f'cannot configure: {e}')
            self._teardown()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start answering turns."""
        self._active = True
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop answering turns; turns that arrive now are dropped, logged and counted."""
        self._active = False
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Free the model and close the topics."""
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop answering and clean up, as cleanup does."""
        self._active = False
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _configure(self) -> None:
        g = self.get_parameter
        settings = {'checkpoint_path': g('checkpoint').value, 'device': g('device').value,
                    'top_k': g('top_k').value, 'waypoint_spacing_m': g('waypoint_spacing').value,
                    'separation_m': g('hypothesis_separation').value,
                    'decode': g('decode').value, 'free_space_only': g('free_space_only').value,
                    'confidence_radius_m': g('confidence_radius').value,
                    'text_precision': g('text_precision').value,
                    'runtime': g('runtime').value}
        # The session is built on the worker thread that runs every turn: torch's OpenMP
        # threads belong to the thread that first ran parallel work, and a model built on one
        # thread and run on another took 1.5x as long per turn.
        built: Future = Future()
        self._stopping = False
        # The choosers reading the bank's answers for a map, a slice at a time while no event
        # waits (slot: '' or a floor's name -> its key, chooser and slices), and the last turn's
        # suggestion waiting for its chooser (slot, probabilities).
        self._preparations: dict[str, tuple] = {}
        self._waiting: tuple | None = None
        self._worker = threading.Thread(target=self._work, args=(built, settings),
                                        name='dialoc_localizer_worker', daemon=True)
        self._worker.start()
        try:
            self.session = built.result()
        except ValueError as e:                    # pick_device: no CUDA here
            raise StartupError(f'{e} (device: one of {DEVICES})') from None
        except (CheckpointError, FileNotFoundError) as e:
            raise StartupError(f'checkpoint: {e}') from None
        s = self.session
        self.chooser = QuestionChooser(s, batch_size=CHOOSER_SLICE)
        self._chooser_for: tuple = ()
        self._questions = DialogQuestions()           # asked and answered in this dialog
        self._suggestion = None
        self._no_question = ''                        # why none is suggested
        self._overlay_bases: dict[str, tuple] = {}     # slot: (map digest and size, image)
        self.get_logger().info(f'loaded {s.checkpoint} ({s.config.model.arch}-'
                               f'{s.config.model.mode}) on {s.device}; decode {s.decode}; '
                               f'text {s.text.precision} in {s.text.runtime}; the step in '
                               f'{s.step_runtime}')
        self._clear_counters()
        source = g('map_source').value
        map_qos = latched_qos(g('map_transient_local').value)
        add = self._entities.append
        if not self.floor_specs:                    # floors: each floor's own topics, below
            if source in ('auto', 'grid'):
                add(self.create_subscription(OccupancyGrid, 'map', self._on_grid, map_qos))
            if source in ('auto', 'image'):
                add(self.create_subscription(Image, 'map_image', self._on_image, map_qos))
            self._sub_waypoints = self.create_subscription(PoseArray, 'waypoints',
                                                           self._on_waypoints, latched_qos())
            add(self._sub_waypoints)
        # As deep as the node's own queue: a burst that arrives while the executor is busy
        # waits in the subscription's history, not overwritten.
        dialog_depth = max(50, g('max_pending_turns').value)
        add(self.create_subscription(String, 'dialog', self._on_dialog, QoSProfile(
            depth=dialog_depth, reliability=ReliabilityPolicy.RELIABLE)))
        pub = self.create_publisher
        self.pub_pose = pub(PoseStamped, '~/pose', output_qos())
        self.pub_pose_cov = pub(PoseWithCovarianceStamped, '~/pose_with_covariance',
                                output_qos())
        self.pub_hypotheses = pub(PoseArray, '~/hypotheses', output_qos())
        self.pub_grid = pub(OccupancyGrid, '~/belief_grid', output_qos())
        self.pub_confidence = pub(Float32, '~/confidence', output_qos())
        self.pub_heatmap = pub(Image, '~/heatmap', output_qos(False))
        self.pub_overlay = pub(Image, '~/heatmap_overlay', output_qos(False))
        self.pub_question = pub(String, '~/suggested_question', output_qos())
        self.pub_initialpose = pub(PoseWithCovarianceStamped, INITIALPOSE_TOPIC, QoSProfile(
            depth=INITIALPOSE_DEPTH, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_diagnostics = pub(DiagnosticArray, '/diagnostics', 10)
        self._entities += [self.pub_pose, self.pub_pose_cov, self.pub_hypotheses, self.pub_grid,
                           self.pub_confidence, self.pub_heatmap, self.pub_overlay,
                           self.pub_question,
                           self.pub_initialpose, self.pub_diagnostics]
        add(self.create_service(Trigger, '~/reset', self._on_reset))
        add(self.create_timer(1.0, self._publish_diagnostics))
        if self.floor_specs:
            self._open_floors(map_qos)

    def _teardown(self) -> None:
        with self._cv:
            self._stopping = True
            self._events.clear()
            self._cv.notify_all()
        if self._worker is not None and self._worker is not threading.current_thread():
            self._worker.join(timeout=60.0)
        self._worker = None
        for entity in self._entities:
            with contextlib.suppress(Exception):
                if hasattr(entity, 'cancel'):
                    entity.cancel()
                    self.destroy_timer(entity)
                elif hasattr(entity, 'publish'):
                    self.destroy_publisher(entity)
                elif hasattr(entity, 'srv_type'):
                    self.destroy_service(entity)
                else:
                    self.destroy_subscription(entity)
        self._entities = []
        self.session = None                         # the model goes with the last reference
        self.floors = None

    def destroy_node(self) -> None:
        """Stop the worker, then destroy the node."""
        self._active = False
        self._teardown()
        super().destroy_node()

    # -- parameters ---------------------------------------------------------------------------

    def _validate_parameters(self, params) -> SetParametersResult:
        for param in params:
            problem = parameter_problem(param.name, param.value)
            if param.name == AMCL_FLOOR and param.value not in self.floor_specs:
                problem = (f'{AMCL_FLOOR}: {param.value!r} is not one of the floors '
                           f'({", ".join(self.floor_specs)})')
            if problem:
                return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        s = self.session
        if s is None:
            return
        sessions = [s] if self.floors is None else list(self.floors.sessions.values())
        for param in params:
            if param.name == AMCL_FLOOR:
                self._put(('amcl_floor', param.value))
                continue
            attribute = {'top_k': 'top_k', 'hypothesis_separation': 'separation_m',
                         'waypoint_spacing': 'waypoint_spacing_m', 'decode': 'decode',
                         'free_space_only': 'free_space_only',
                         'confidence_radius': 'confidence_radius_m'}.get(param.name)
            if attribute:
                for session in sessions:
                    setattr(session, attribute, param.value)

    def _warn(self, key: str, message: str, once: bool = False) -> None:
        if once and key in self._warned:
            return
        self._warned.add(key)
        self.get_logger().warning(message)

    # -- inputs (executor thread: convert, queue, return) -------------------------------------

    def _put(self, event: tuple) -> None:
        with self._cv:
            if self._stopping:
                return
            self._events.append(event)
            if event[0] == 'turn':
                limit = self.get_parameter('max_pending_turns').value
                turns = [e for e in self._events if e[0] == 'turn']
                if len(turns) > limit:
                    self._events.remove(turns[0])
                    self._turns_dropped += 1
                    self.get_logger().warning(
                        f'more than {limit} turns waiting (max_pending_turns): dropped the '
                        f'oldest, {self._turns_dropped} dropped so far')
            self._cv.notify_all()

    def _on_grid(self, msg: OccupancyGrid) -> None:
        self.maps_received += 1
        try:
            grid = conversions.grid_from_occupancy(msg, source='map')
        except MapError as e:
            self._warn('map', f'ignoring map: {e}')
            return
        self._put(('map', grid, msg.header, bytes(msg.data) + repr(msg.info).encode(),
                   'map (nav_msgs/OccupancyGrid)'))

    def _on_image(self, msg: Image) -> None:
        self.maps_received += 1
        try:
            grid = conversions.grid_from_image(
                msg, self.get_parameter('map_image.resolution').value,
                list(self.get_parameter('map_image.origin').value))
        except MapError as e:
            self._warn('map_image', f'ignoring map_image: {e}')
            return
        self._put(('map', grid, msg.header, bytes(msg.data) + f'{msg.width}x{msg.height}'
                   f'{msg.encoding}{grid.resolution_m}{grid.origin}'.encode(),
                   'map_image (sensor_msgs/Image)'))

    def _on_waypoints(self, msg: PoseArray) -> None:
        self.waypoints_received += 1
        self._put(('waypoints', msg))

    def _on_dialog(self, msg: String) -> None:
        if not self._active:
            with self._cv:
                self._turns_dropped += 1
            self.get_logger().warning(f'turn dropped: the node is not active '
                                      f'({self._turns_dropped} dropped so far)')
            return
        if self.session is not None and self.session.map is None:
            self._warn('no_map', 'turn received before any map: queued until one arrives',
                       once=True)
        self._put(('turn', msg.data))

    def _on_reset(self, request, response):
        done = threading.Event()
        self._put(('reset', done))
        response.success = done.wait(timeout=30.0)
        response.message = 'dialog state cleared' if response.success else \
            'the worker did not clear the dialog within 30 s'
        if response.success and (self.session is None or self.session.map is None):
            response.message += ' (no map yet)'
        return response

    def pending_turns(self) -> list[str]:
        """Return the turns waiting to be answered, oldest first."""
        with self._cv:
            return [e[1] for e in self._events if e[0] == 'turn']

    # -- the worker: maps, waypoints and turns in arrival order -------------------------------

    def _holding(self) -> bool:
        """Tell whether turns wait: no map yet, or the new map's waypoints have not come."""
        if self.session is None or self.session.map is None:
            return True
        if self.floors is not None:
            return bool(self.floors.missing)
        if self._hold_until is None:
            return False
        if time.monotonic() < self._hold_until:
            return True
        self._hold_until = None
        wait = self.get_parameter('waypoints_wait_s').value
        self.get_logger().warning(f'no waypoints for the new map within {wait:.1f} s '
                                  '(waypoints_wait_s): grid waypoints are used')
        self._prepare_soon('')
        return False

    def _next_event(self) -> tuple | None:
        """Pop the next event to handle (under the lock): turns wait while they must."""
        if self._hold_until is not None and time.monotonic() >= self._hold_until:
            self._holding()             # no waypoints came: say so now, not at the next turn
        if not self._events:
            return None
        if self._events[0][0] != 'turn' or not self._holding():
            return self._events.popleft()
        for event in self._events:                  # turns wait: a map or waypoints may not
            if event[0] != 'turn':
                self._events.remove(event)
                return event
        return None

    def _work(self, built: Future, settings: dict[str, Any]) -> None:
        try:
            session = LocalizerSession(**settings)
        except BaseException as e:                 # noqa: B902 handed to _configure
            built.set_exception(e)
            return
        memory.give_back_freed_memory()             # what the load made and dropped
        built.set_result(session)
        while True:
            with self._cv:
                while True:
                    if self._stopping:
                        return
                    event = self._next_event()
                    if event is not None or self._preparations:
                        break
                    left = None if self._hold_until is None else \
                        max(0.0, self._hold_until - time.monotonic()) + 0.001
                    self._cv.wait(timeout=left)
            if not self._handle(event or ('preparation',)) and not self.context.ok():
                return

    def _handle(self, event: tuple) -> bool:
        """Handle one event; False (and an error logged, while the context is up) if it failed."""
        try:
            with unless_shut_down(self.context):
                getattr(self, f'_handle_{event[0]}')(*event[1:])
            return True
        except Exception as e:                      # a bug: say so, keep serving
            if self.context.ok():
                self.get_logger().error(f'{event[0]} failed: {type(e).__name__}: {e}')
            if event[0] == 'reset':
                event[1].set()
            return False

    def _handle_map(self, grid: GridMap, header: Header, content: bytes, source: str) -> None:
        s = self.session
        frame = header.frame_id or self.get_parameter('frame_id').value
        digest = hashlib.sha1(content + frame.encode()).hexdigest()
        if digest == self._map_digest:
            return                                    # the same map again: keep the dialog
        if self._map_digest and s.turns:
            self.get_logger().info('new map mid-dialog: the dialog state is reset')
        s.set_map(grid)
        memory.give_back_freed_memory()             # the parse's and readers' arrays
        self.map_frame, self._map_digest, self._suggestion = frame, digest, None
        self._questions.reset()
        self._no_question, self._waiting = '', None
        self._handoff_xy = None
        self.get_logger().info(f'map {grid.cols} x {grid.rows} cells at '
                               f'{grid.resolution_m:.3f} m in frame {frame!r} from {source}; '
                               f'encoded in {s.map_encode_s * 1000:.0f} ms')
        self._hold_until = None
        if self._waypoints_msg is not None and not self._waypoints_used:
            self._apply_waypoints(self._waypoints_msg)   # they came ahead of their map
            return
        # The last waypoints answered turns on the old map: they are not this map's.
        self._waypoints_msg = None
        wait = self.get_parameter('waypoints_wait_s').value
        if wait > 0 and self.count_publishers(self._sub_waypoints.topic_name) > 0:
            self._hold_until = time.monotonic() + wait
        else:
            self._prepare_soon('')

    def _handle_waypoints(self, msg: PoseArray) -> None:
        self._waypoints_msg, self._waypoints_used = msg, False
        if self.session.map is not None:
            self._hold_until = None
            self._apply_waypoints(msg)

    def _apply_waypoints(self, msg: PoseArray) -> None:
        if msg.header.frame_id and msg.header.frame_id != self.map_frame:
            self._warn('waypoints_frame', f'ignoring waypoints in frame '
                       f'{msg.header.frame_id!r}: the map is in {self.map_frame!r}')
            self.session.set_waypoints(None)
            self._waypoints_dropped = (0, 0)
            return
        dropped = self.session.set_waypoints(conversions.waypoints_from_pose_array(msg))
        # Said at the next answered turn, not now: a new map and its waypoints often arrive
        # together, and waypoints applied to the old map for a moment are re-applied.
        self._waypoints_dropped = (dropped, len(msg.poses))
        self._prepare_soon('')

    def _handle_reset(self, done: threading.Event) -> None:
        with self._cv:
            # Turns sent before the reset belong to the dialog it ends.
            stale = [e for e in self._events if e[0] == 'turn']
            for event in stale:
                self._events.remove(event)
            self._turns_dropped += len(stale)
        if stale:
            self.get_logger().warning(f'reset: {len(stale)} turns still waiting were dropped')
        (self.session if self.floors is None else self.floors).reset()
        self._handoff_xy, self._suggestion, self._waiting = None, None, None
        self._questions.reset()
        self._no_question = ''
        done.set()

    def _handle_turn(self, text: str) -> None:
        """Apply one turn on the map, or on every floor's, and publish what it gives."""
        started = time.perf_counter()
        try:
            result = (self.session if self.floors is None else self.floors).add_turn(text)
        except TurnError as e:
            self._turns_ignored += 1
            self._warn('empty', f'ignoring turn: {e}')
            return
        if self.floors is None:
            beliefs, picked, latency_s = {'': result}, result, result.latency_s
            dropped, given = self._waypoints_dropped
            if dropped:
                self._warn('waypoints_outside', f'{dropped} of {given} waypoints lie off the '
                           'map (or are not finite) and are ignored')
            self._waypoints_dropped = (0, 0)
            self._waypoints_used = self._waypoints_msg is not None
        else:
            beliefs, picked = result.beliefs, result.picked
            latency_s = time.perf_counter() - started
        for name, belief in beliefs.items():
            where = f' (floor {name})' if name else ''
            for note in belief.warnings:
                self._warn(f'turn: {note[:40]}', f'turn {result.turn}{where}: {note}')
        self._turns_applied += 1
        self._last_latency_s = latency_s
        self._last_confidence, self._last_free_mass = result.confidence, picked.free_mass
        self._last_heard = picked.heard
        self._questions.observe(text, None if self._suggestion is None
                                else self._suggestion.question.qid)
        if self.floors is None:
            self._publish_outputs(result)
        else:
            self._publish_floor_outputs(result)

    # -- outputs ------------------------------------------------------------------------------

    def _publish_outputs(self, belief) -> None:
        # The pose first: it is what a robot stack waits for. The latched outputs always go
        # out (a late subscriber gets them); the two images, volatile and the costliest to
        # build on a large map, only when someone listens.
        header = Header(frame_id=self.map_frame, stamp=self.get_clock().now().to_msg())
        self._hand_off(belief, self._publish_pose(header, belief, belief.confidence))
        self._publish_maps(header, belief, self.session.map, '', self._map_digest)
        # Only for a listener: reading the bank's answers on a new map takes a second or more,
        # in slices between turns; the suggestion waits for it.
        if self.pub_question.get_subscription_count():
            if self._prepared('') is not None:
                self._publish_suggestion(belief.probabilities)
            else:
                self._wait_for_chooser('', belief.probabilities)

    def _publish_pose(self, header: Header, belief, confidence: float
                      ) -> PoseWithCovarianceStamped:
        """
        Publish a belief's pose, covariance, confidence and hypotheses: the small outputs.

        Returns the pose with covariance, for the AMCL hand-off, which goes out before the
        map-sized outputs (:meth:`_publish_maps`) are built.
        """
        self.pub_pose.publish(conversions.pose_stamped(header, belief.pose_xy))
        with_covariance = conversions.pose_with_covariance(header, belief.pose_xy,
                                                           belief.covariance_xy)
        self.pub_pose_cov.publish(with_covariance)
        self.pub_confidence.publish(Float32(data=float(confidence)))
        self.pub_hypotheses.publish(conversions.pose_array(header, belief.hypotheses))
        return with_covariance

    def _publish_maps(self, header: Header, belief, grid: GridMap, slot: str,
                      digest: str) -> None:
        """
        Publish a belief's map-sized outputs: the belief grid, heatmap and overlay.

        ``slot`` and ``digest`` name the map the overlay is drawn on (:meth:`_overlay_map`).
        """
        # The map-sized outputs go out as CDR bytes built with one copy of their array.
        self.pub_grid.publish(conversions.serialized(
            conversions.belief_grid_parts(header, belief.heatmap, grid)))
        if self.pub_heatmap.get_subscription_count():
            self.pub_heatmap.publish(conversions.serialized(
                conversions.heatmap_parts(header, belief.heatmap)))
        if self.pub_overlay.get_subscription_count():
            self.pub_overlay.publish(conversions.serialized(conversions.overlay_parts(
                header, self._overlay_map(grid, slot, digest), belief.heatmap)))

    def _publish_suggestion(self, probabilities: np.ndarray) -> None:
        """Publish ``self.chooser``'s question for the belief; none asked or answered again."""
        # Nothing (an empty string) when no question would help.
        self._suggestion, self._no_question = next_question(
            self.chooser, probabilities, self._questions.done)
        self.pub_question.publish(String(data='' if self._suggestion is None
                                         else self._suggestion.wording))

    # -- the question bank, read for each map in the worker's idle time ----------------------

    def _chooser_key(self, slot: str) -> tuple:
        """Return what a chooser is prepared for: the slot's map and waypoints."""
        if not slot:
            return (self._map_digest, id(self.session.waypoints_xy))
        return (self._floor_digest[slot], id(self.floors[slot].waypoints_xy))

    def _prepared(self, slot: str) -> QuestionChooser | None:
        """Return the slot's chooser if it is prepared for its map and waypoints, else None."""
        key = self._chooser_key(slot)
        if not slot:
            return self.chooser if self._chooser_for == key and self.chooser.ready else None
        entry = self._floor_choosers.get(slot)
        return entry[1] if entry is not None and entry[0] == key else None

    def _prepare_soon(self, slot: str) -> None:
        """Start reading the bank's answers for the slot's map, if someone listens."""
        if not self.pub_question.get_subscription_count() or self._prepared(slot) is not None:
            return
        key = self._chooser_key(slot)
        if self._preparations.get(slot, ((),))[0] == key:
            return
        chooser = self.chooser if not slot else \
            QuestionChooser(self.floors[slot], batch_size=CHOOSER_SLICE)
        self._preparations[slot] = (key, chooser, chooser.preparing())

    def _wait_for_chooser(self, slot: str, probabilities: np.ndarray) -> None:
        """Suggest for this belief once the slot's chooser is ready (a newer turn replaces it)."""
        self._prepare_soon(slot)
        self._waiting = (slot, probabilities)
        self._suggestion, self._no_question = None, 'the question bank is being read for the map'

    def _handle_preparation(self) -> None:
        """Run one slice of a chooser's preparation: the waiting turn's first."""
        slot = self._waiting[0] if self._waiting is not None and \
            self._waiting[0] in self._preparations else next(iter(self._preparations))
        key, chooser, slices = self._preparations[slot]
        if key != self._chooser_key(slot):            # its map or waypoints changed since
            del self._preparations[slot]
            return
        try:
            next(slices)
            return
        except StopIteration:
            del self._preparations[slot]
        except Exception:
            del self._preparations[slot]              # said by _handle; not tried again
            raise
        if not slot:
            self._chooser_for = key
        else:
            self._floor_choosers[slot] = (key, chooser)
        if self._waiting is not None and self._waiting[0] == slot:
            probabilities, self._waiting = self._waiting[1], None
            self.chooser = chooser
            self._publish_suggestion(probabilities)

    def _overlay_map(self, grid: GridMap, slot: str, digest: str) -> np.ndarray:
        """Return the map image the overlay is drawn on, scaled once per map and size."""
        key = (digest, self.get_parameter('overlay_max_side').value)
        if self._overlay_bases.get(slot, ((),))[0] != key:     # slot: '' or a floor's name
            self._overlay_bases[slot] = (key, conversions.display_rgb(grid.rgb, key[1]))
        return self._overlay_bases[slot][1]

    def _hand_off(self, belief, msg: PoseWithCovarianceStamped) -> None:
        """Give AMCL the pose once confident, and again when it has moved ``min_move``."""
        g = self.get_parameter
        if not g('initialpose.publish').value or \
                belief.confidence < g('initialpose.min_confidence').value:
            return
        if self._handoff_xy is not None and math.dist(self._handoff_xy, belief.pose_xy) <= \
                g('initialpose.min_move').value:
            return
        self.pub_initialpose.publish(msg)
        self._handoff_xy = belief.pose_xy
        self._initialposes += 1
        x, y = belief.pose_xy
        self.get_logger().info(f'initial pose x={x:.2f} y={y:.2f} m handed to AMCL on '
                               f'{INITIALPOSE_TOPIC} (confidence {belief.confidence:.2f})')

    def _publish_diagnostics(self) -> None:
        s = self.session
        if s is None:
            return
        status = DiagnosticStatus(name=f'{self.get_name()}: localizer',
                                  hardware_id=str(s.device))
        status.level = DiagnosticStatus.OK if s.map is not None else DiagnosticStatus.WARN
        status.message = ('localizing' if self._active else 'inactive') \
            if s.map is not None else 'waiting for a map'
        if self._turns_dropped:
            status.level = max(status.level, DiagnosticStatus.WARN)
            status.message += f'; {self._turns_dropped} turns dropped'
        with self._cv:
            waiting = sum(1 for e in self._events if e[0] == 'turn')
        values = {'map_received': str(s.map is not None), 'active': str(self._active),
                  'turns_applied': self._turns_applied, 'turns_in_dialog': s.turns,
                  'turns_ignored': self._turns_ignored, 'turns_dropped': self._turns_dropped,
                  'turns_pending': waiting,
                  'last_turn_latency_ms': f'{self._last_latency_s * 1000:.1f}',
                  'confidence': f'{self._last_confidence:.3f}',
                  'belief_on_free_space': f'{self._last_free_mass:.3f}',
                  'initial_poses_published': self._initialposes,
                  'map_encode_ms': f'{s.map_encode_s * 1000:.1f}', 'decode': s.decode,
                  'model': f'{s.config.model.arch}-{s.config.model.mode}',
                  'checkpoint': s.checkpoint, 'device': str(s.device)}
        if s.turn_reader is not None:               # the fact filter's reading of the last turn
            values['facts_heard'] = '; '.join(self._last_heard)
        if self._suggestion is not None:
            values.update(suggested_question=self._suggestion.question.qid,
                          suggested_question_gain=f'{self._suggestion.gain:.4f}',
                          suggested_question_criterion=self.chooser.criterion,
                          suggest_ms=f'{self._suggestion.seconds * 1000:.1f}')
        elif self._no_question:
            values.update(suggested_question='', suggested_question_none=self._no_question)
        if self.floors is not None:
            self._floor_diagnostics(status, values)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        with unless_shut_down(self.context):
            self.pub_diagnostics.publish(msg)

    # -- floors: one map per floor, one belief over the building ------------------------------

    def _open_floors(self, map_qos: QoSProfile) -> None:
        """Serve every floor: a session each, its map and waypoints inputs, its outputs."""
        specs = self.floor_specs
        self.floors = MultiFloorSession(self.session, list(specs),
                                        [f.level for f in specs.values()], self.floor_pick)
        self._floor_digest = dict.fromkeys(specs, '')
        self._floor_frames: dict[str, tuple[str, str]] = {}    # (outputs', map header's)
        self._floor_waypoints: dict[str, PoseArray] = {}
        self._floor_choosers: dict[str, tuple] = {}
        add, pub = self._entities.append, self.create_publisher
        self.pub_floor = pub(String, '~/floor', output_qos())
        add(self.pub_floor)
        self.floor_pubs: dict[str, dict[str, Any]] = {}
        for name, spec in specs.items():
            if spec.map_file:
                try:
                    grid = load_map_file(spec.map_file, spec.resolution)
                except MapError as e:
                    raise StartupError(f'floors.{name}.map_file: {e}') from None
                if not spec.map_file.lower().endswith(('.yaml', '.yml')):
                    grid = replace(grid, origin=spec.origin)
                content = grid.rgb.tobytes() + repr((grid.resolution_m, grid.origin)).encode()
                self._put(('floor_map', name, grid, Header(), content,
                           f'map_file {spec.map_file}'))
            elif spec.map_image_topic:
                add(self.create_subscription(Image, spec.map_image_topic, functools.partial(
                    self._on_floor_image, name), map_qos))
            else:
                add(self.create_subscription(OccupancyGrid, spec.map_topic, functools.partial(
                    self._on_floor_grid, name), map_qos))
            add(self.create_subscription(PoseArray, spec.waypoints_topic, functools.partial(
                self._on_floor_waypoints, name), latched_qos()))
            self.floor_pubs[name] = {
                'heatmap': pub(Image, f'~/{name}/heatmap', output_qos(False)),
                'belief_grid': pub(OccupancyGrid, f'~/{name}/belief_grid', output_qos()),
                'hypotheses': pub(PoseArray, f'~/{name}/hypotheses', output_qos())}
            self._entities += list(self.floor_pubs[name].values())
        self.get_logger().info(f'floors {", ".join(specs)} (lowest first); /initialpose only '
                               f'for {self.get_parameter(AMCL_FLOOR).value!r} ({AMCL_FLOOR})')

    def _on_floor_grid(self, name: str, msg: OccupancyGrid) -> None:
        self.maps_received += 1
        topic = self.floor_specs[name].map_topic
        try:
            grid = conversions.grid_from_occupancy(msg, source=topic)
        except MapError as e:
            self._warn(f'map {name}', f'ignoring the map of floor {name!r}: {e}')
            return
        self._put(('floor_map', name, grid, msg.header,
                   bytes(msg.data) + repr(msg.info).encode(),
                   f'{topic} (nav_msgs/OccupancyGrid)'))

    def _on_floor_image(self, name: str, msg: Image) -> None:
        self.maps_received += 1
        spec = self.floor_specs[name]
        try:
            grid = conversions.grid_from_image(msg, spec.resolution, list(spec.origin),
                                               source=spec.map_image_topic)
        except MapError as e:
            self._warn(f'map {name}', f'ignoring the map of floor {name!r}: {e}')
            return
        self._put(('floor_map', name, grid, msg.header, bytes(msg.data) +
                   f'{msg.width}x{msg.height}{msg.encoding}'.encode(),
                   f'{spec.map_image_topic} (sensor_msgs/Image)'))

    def _on_floor_waypoints(self, name: str, msg: PoseArray) -> None:
        self.waypoints_received += 1
        self._put(('floor_waypoints', name, msg))

    def _handle_floor_map(self, name: str, grid: GridMap, header: Header, content: bytes,
                          source: str) -> None:
        frame = self.floor_specs[name].frame or header.frame_id or \
            self.get_parameter('frame_id').value
        digest = hashlib.sha1(content + frame.encode()).hexdigest()
        if digest == self._floor_digest[name]:
            return                                    # the same map again: keep the dialog
        if self.floors.turns:
            self.get_logger().info(f'new map of floor {name!r} mid-dialog: the dialog state '
                                   'is reset on every floor')
        self.floors.set_map(name, grid)
        memory.give_back_freed_memory()
        self._floor_digest[name] = digest
        self._floor_frames[name] = (frame, header.frame_id or frame)
        self._suggestion, self._no_question, self._handoff_xy = None, '', None
        self._waiting = None
        self._questions.reset()
        self.get_logger().info(f'floor {name!r}: map {grid.cols} x {grid.rows} cells at '
                               f'{grid.resolution_m:.3f} m in frame {frame!r} from {source}; '
                               f'encoded in {self.floors[name].map_encode_s * 1000:.0f} ms')
        if name in self._floor_waypoints:             # they came ahead of their map
            self._apply_floor_waypoints(name, self._floor_waypoints[name])
        else:
            self._prepare_soon(name)

    def _handle_floor_waypoints(self, name: str, msg: PoseArray) -> None:
        self._floor_waypoints[name] = msg
        if self.floors[name].map is not None:
            self._apply_floor_waypoints(name, msg)

    def _apply_floor_waypoints(self, name: str, msg: PoseArray) -> None:
        if msg.header.frame_id and msg.header.frame_id not in self._floor_frames[name]:
            self._warn(f'waypoints_frame {name}', f'ignoring the waypoints of floor {name!r} '
                       f'in frame {msg.header.frame_id!r}: its map is in '
                       f'{self._floor_frames[name][0]!r}')
            self.floors.set_waypoints(name, None)
            return
        dropped = self.floors.set_waypoints(name, conversions.waypoints_from_pose_array(msg))
        if dropped:
            self._warn(f'waypoints_outside {name}', f'floor {name!r}: {dropped} of '
                       f'{len(msg.poses)} waypoints lie off its map (or are not finite) and '
                       'are ignored')
        self._prepare_soon(name)

    def _publish_floor_outputs(self, building: BuildingBelief) -> None:
        # The building's outputs are the picked floor's, in its frame; then each floor's own,
        # its heatmap and belief grid scaled by its share (one belief over the building).
        stamp = self.get_clock().now().to_msg()
        headers = {n: Header(frame_id=self._floor_frames[n][0], stamp=stamp)
                   for n in self.floors.names}
        name, picked = building.floor, building.picked
        self.pub_floor.publish(String(data=name))
        self._hand_off_floor(building, self._publish_pose(headers[name], picked,
                                                          building.confidence))
        self._publish_maps(headers[name], picked, self.floors[name].map, name,
                           self._floor_digest[name])
        top = max(building.shares.values())
        for floor, belief in building.beliefs.items():
            pubs, scale = self.floor_pubs[floor], building.shares[floor] / top
            heat = belief.heatmap if scale == 1.0 else belief.heatmap * np.float32(scale)
            pubs['hypotheses'].publish(conversions.pose_array(headers[floor],
                                                              belief.hypotheses))
            pubs['belief_grid'].publish(conversions.serialized(conversions.belief_grid_parts(
                headers[floor], heat, self.floors[floor].map)))
            if pubs['heatmap'].get_subscription_count():
                pubs['heatmap'].publish(conversions.serialized(
                    conversions.heatmap_parts(headers[floor], heat)))
        if self.pub_question.get_subscription_count():
            chooser = self._prepared(name)
            if chooser is not None:
                self.chooser = chooser
                self._publish_suggestion(picked.probabilities)
            else:
                self._wait_for_chooser(name, picked.probabilities)

    def _hand_off_floor(self, building: BuildingBelief, msg: PoseWithCovarianceStamped) -> None:
        """Hand the pose to AMCL only while the belief picks the floor AMCL runs on."""
        if building.floor != self.get_parameter(AMCL_FLOOR).value:
            return
        self._hand_off(types.SimpleNamespace(confidence=building.confidence,
                                             pose_xy=building.picked.pose_xy), msg)

    def _handle_amcl_floor(self, floor: str) -> None:
        """AMCL runs on another floor's map now: hand it the pose there if picked and sure."""
        self._handoff_xy = None
        self.get_logger().info(f'{AMCL_FLOOR} is now {floor!r}: /initialpose goes out while '
                               'the belief picks it')
        building = self.floors.last if self.floors is not None else None
        if building is not None and building.floor == floor:
            header = Header(frame_id=self._floor_frames[floor][0],
                            stamp=self.get_clock().now().to_msg())
            self._hand_off_floor(building, conversions.pose_with_covariance(
                header, building.picked.pose_xy, building.picked.covariance_xy))

    def _floor_diagnostics(self, status: DiagnosticStatus, values: dict[str, Any]) -> None:
        """Add the floors to the status: the picked one, each one's share, maps missing."""
        floors, building = self.floors, self.floors.last
        missing = floors.missing
        values.update(map_received=str(not missing), floors=', '.join(floors.names),
                      floors_without_map=', '.join(missing),
                      floor='' if building is None else building.floor,
                      floor_named=str(building is not None and building.named),
                      amcl_floor=self.get_parameter(AMCL_FLOOR).value,
                      floor_pick=self.floors.pick)
        for name in floors.names:
            values[f'floor_share.{name}'] = '' if building is None else \
                f'{building.shares[name]:.3f}'
        if missing:
            status.level = DiagnosticStatus.WARN
            status.message = f'waiting for the map of floor {", ".join(missing)}' + \
                (f'; {self._turns_dropped} turns dropped' if self._turns_dropped else '')


@contextlib.contextmanager
def unless_shut_down(context):
    """
    Let rclpy calls fail quietly once ``context`` is shut down, and only then.

    SIGINT shuts the context down from its handler, so a publish in a callback, or the
    executor building its next wait set after its ok() check, raises rclpy's RCLError.
    """
    try:
        yield
    except RuntimeError:                           # rclpy's RCLError: the context is invalid
        if context.ok():
            raise


def main(args: list[str] | None = None) -> int:
    """Run the node: ``ros2 run dialoc_ros localizer`` (or the ``localizer`` console script)."""
    profile = transport.use_packaged_profile()
    memory.keep_freed_memory()
    rclpy.init(args=args)
    logger = rclpy.logging.get_logger(NODE_NAME)
    node = None
    try:
        node = LocalizerNode()
        if profile:
            logger.info(f'Fast DDS profile {profile} (large outputs by shared memory; set '
                        'FASTRTPS_DEFAULT_PROFILES_FILE to use your own)')
        with unless_shut_down(node.context):
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is None:                           # it never started: as a failed start
            logger.info('stopped during start-up')
            return 1
    except StartupError as e:
        logger.fatal(f'cannot start: {e}')
        return 1
    except Exception as e:                         # noqa: B902 a signal during start-up
        if rclpy.ok():
            raise
        logger.info(f'stopped during start-up ({type(e).__name__})')
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
