"""
The ``localizer`` node: DiaLoc-e on a robot, one state update per dialog turn.

Inputs ``map`` (nav_msgs/OccupancyGrid) or ``map_image`` (sensor_msgs/Image with the
``map_image.*`` parameters), optional ``waypoints`` (geometry_msgs/PoseArray) and ``dialog``
(std_msgs/String, one message per turn). After every applied turn it publishes, in the map's
frame, ``~/pose``, ``~/pose_with_covariance``, ``~/hypotheses``, ``~/heatmap``,
``~/heatmap_overlay``, ``~/belief_grid`` and, while someone listens, ``~/suggested_question``
(the bank question expected to narrow the belief most); ``/diagnostics`` once a second;
``~/reset``
clears the dialog. The node only translates messages: the work is in
:class:`dialoc_ros.localizer.session.LocalizerSession`.
"""

from __future__ import annotations

from collections import deque
import contextlib
import hashlib
import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from dialoc_ros.localizer.choose import QuestionChooser
from dialoc_ros.localizer.maps import GridMap, MapError
from dialoc_ros.localizer.questions import match_question
from dialoc_ros.localizer.session import LocalizerSession, TurnError
from dialoc_ros.model.checkpoint import CheckpointError
from dialoc_ros.ros import conversions
from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

NODE_NAME = 'dialoc_localizer'
MAP_SOURCES = ('auto', 'grid', 'image')


def latched_qos(transient_local: bool = True) -> QoSProfile:
    """Reliable, depth 1, transient_local (late joiners get the last message) or volatile."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                      else DurabilityPolicy.VOLATILE)


def _described(description: str, read_only: bool = False, **ranges: Any) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if 'float_range' in ranges:
        lo, hi = ranges['float_range']
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if 'int_range' in ranges:
        lo, hi = ranges['int_range']
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


class LocalizerNode(Node):
    """Dialog-based localization on a map; takes ``**kwargs`` of rclpy.node.Node."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        p = self.declare_parameter
        p('checkpoint', 'default', _described(
            'DiaLoc checkpoint file; "default" is the one bundled with the package', True))
        p('device', 'cpu', _described('torch device: cpu, cuda or auto', True))
        p('frame_id', 'map', _described("frame of the outputs when the map's header has none"))
        p('top_k', 5, _described('number of distinct waypoint hypotheses', int_range=(1, 100)))
        p('waypoint_spacing', 2.0, _described(
            'metres between grid waypoints when no waypoints topic is given',
            float_range=(0.1, 50.0)))
        p('hypothesis_separation', 2.0, _described(
            'minimum distance (m) between two hypotheses', float_range=(0.0, 50.0)))
        p('map_source', 'auto', _described('which map input to use: auto, grid or image', True))
        p('map_transient_local', True, _described(
            'subscribe to map and map_image as transient_local (else volatile)', True))
        p('map_image.resolution', 0.05, _described(
            'metres per pixel of map_image', float_range=(1e-4, 100.0)))
        p('map_image.origin', [0.0, 0.0, 0.0], _described(
            '[x, y, yaw] of the bottom-left pixel of map_image in the map frame'))
        p('max_pending_turns', 20, _described(
            'turns kept while no map has arrived (oldest dropped)', int_range=(1, 10000)))
        self.add_on_set_parameters_callback(self._validate_parameters)

        checkpoint = self.get_parameter('checkpoint').value
        device = self.get_parameter('device').value
        if device == 'auto':
            import torch

            device = 'cuda' if torch.cuda.is_available() else 'cpu'
        self.session = LocalizerSession(
            checkpoint, device, top_k=self.get_parameter('top_k').value,
            waypoint_spacing_m=self.get_parameter('waypoint_spacing').value,
            separation_m=self.get_parameter('hypothesis_separation').value)
        self.get_logger().info(f'loaded {self.session.checkpoint} '
                               f'({self.session.config.model.arch}-'
                               f'{self.session.config.model.mode}) on {device}')
        self.map_frame = ''
        self._map_digest = ''
        self._waypoints_msg: PoseArray | None = None
        self._waypoints_dropped = (0, 0)                 # (dropped, given), not yet reported
        self._pending: deque[str] = deque()
        self._last_latency_s = 0.0
        self._turns_applied = 0
        self._turns_ignored = 0
        self._warned: set[str] = set()
        self.maps_received = 0             # every map message, used or not (for replay)
        self.chooser = QuestionChooser(self.session)
        self._chooser_for: tuple = ()
        self._asked: list[str] = []
        self._suggestion = None
        self.waypoints_received = 0

        source = self.get_parameter('map_source').value
        map_qos = latched_qos(self.get_parameter('map_transient_local').value)
        if source in ('auto', 'grid'):
            self.create_subscription(OccupancyGrid, 'map', self._on_grid, map_qos)
        if source in ('auto', 'image'):
            self.create_subscription(Image, 'map_image', self._on_image, map_qos)
        self.create_subscription(PoseArray, 'waypoints', self._on_waypoints, latched_qos())
        self.create_subscription(String, 'dialog', self._on_dialog,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
        out = latched_qos()
        self.pub_pose = self.create_publisher(PoseStamped, '~/pose', out)
        self.pub_pose_cov = self.create_publisher(PoseWithCovarianceStamped,
                                                  '~/pose_with_covariance', out)
        self.pub_hypotheses = self.create_publisher(PoseArray, '~/hypotheses', out)
        self.pub_grid = self.create_publisher(OccupancyGrid, '~/belief_grid', out)
        volatile = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_heatmap = self.create_publisher(Image, '~/heatmap', volatile)
        self.pub_overlay = self.create_publisher(Image, '~/heatmap_overlay', volatile)
        self.pub_question = self.create_publisher(String, '~/suggested_question', out)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(1.0, self._publish_diagnostics)

    # -- parameters ---------------------------------------------------------------------------

    def _validate_parameters(self, params) -> SetParametersResult:
        for param in params:
            if param.name == 'map_image.origin':
                value = list(param.value or [])
                if len(value) != 3 or not all(math.isfinite(float(v)) for v in value):
                    return SetParametersResult(successful=False,
                                               reason='map_image.origin must be [x, y, yaw]')
            if param.name == 'map_source' and param.value not in MAP_SOURCES:
                return SetParametersResult(successful=False,
                                           reason=f'map_source must be one of {MAP_SOURCES}')
            if param.name == 'frame_id' and not str(param.value).strip():
                return SetParametersResult(successful=False, reason='frame_id is empty')
        if hasattr(self, 'session'):
            for param in params:
                if param.name == 'top_k':
                    self.session.top_k = int(param.value)
                elif param.name == 'hypothesis_separation':
                    self.session.separation_m = float(param.value)
                elif param.name == 'waypoint_spacing':
                    self.session.waypoint_spacing_m = float(param.value)
        return SetParametersResult(successful=True)

    def _warn(self, key: str, message: str, once: bool = False) -> None:
        if once and key in self._warned:
            return
        self._warned.add(key)
        self.get_logger().warning(message)

    # -- inputs -------------------------------------------------------------------------------

    def _on_grid(self, msg: OccupancyGrid) -> None:
        self.maps_received += 1
        try:
            grid = conversions.grid_from_occupancy(msg, source='map')
        except MapError as e:
            self._warn('map', f'ignoring map: {e}')
            return
        self._use_map(grid, msg.header, bytes(msg.data) + repr(msg.info).encode())

    def _on_image(self, msg: Image) -> None:
        self.maps_received += 1
        try:
            grid = conversions.grid_from_image(
                msg, self.get_parameter('map_image.resolution').value,
                list(self.get_parameter('map_image.origin').value))
        except MapError as e:
            self._warn('map_image', f'ignoring map_image: {e}')
            return
        self._use_map(grid, msg.header, bytes(msg.data) + f'{msg.width}x{msg.height}'
                      f'{msg.encoding}'.encode())

    def _use_map(self, grid: GridMap, header: Header, content: bytes) -> None:
        frame = header.frame_id or self.get_parameter('frame_id').value
        digest = hashlib.sha1(content + frame.encode()).hexdigest()
        if digest == self._map_digest:
            return                                    # the same map again: keep the dialog
        if self._map_digest and self.session.turns:
            self.get_logger().info('new map mid-dialog: the dialog state is reset')
        self.session.set_map(grid)
        self.map_frame, self._map_digest, self._asked = frame, digest, []
        self.get_logger().info(f'map {grid.cols} x {grid.rows} cells at '
                               f'{grid.resolution_m:.3f} m in frame {frame!r}; encoded in '
                               f'{self.session.map_encode_s * 1000:.0f} ms')
        if self._waypoints_msg is not None:
            self._apply_waypoints(self._waypoints_msg)
        while self._pending:
            self._apply_turn(self._pending.popleft())

    def _on_waypoints(self, msg: PoseArray) -> None:
        self.waypoints_received += 1
        self._waypoints_msg = msg
        if self.session.map is not None:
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

    def _on_dialog(self, msg: String) -> None:
        if self.session.map is None:
            limit = self.get_parameter('max_pending_turns').value
            if len(self._pending) >= limit:
                self._pending.popleft()
                self._warn('pending', f'more than {limit} turns before any map: dropping the '
                           'oldest')
            self._pending.append(msg.data)
            self._warn('no_map', 'turn received before any map: queued until one arrives',
                       once=True)
            return
        self._apply_turn(msg.data)

    def _apply_turn(self, text: str) -> None:
        try:
            belief = self.session.add_turn(text)
        except TurnError as e:
            self._turns_ignored += 1
            self._warn('empty', f'ignoring turn: {e}')
            return
        for note in belief.warnings:
            self._warn('turn', f'turn {belief.turn}: {note}')
        dropped, given = self._waypoints_dropped
        if dropped:
            self._warn('waypoints_outside', f'{dropped} of {given} waypoints lie off the map '
                       '(or are not finite) and are ignored')
        self._waypoints_dropped = (0, 0)
        self._turns_applied += 1
        self._last_latency_s = belief.latency_s
        asked = match_question(text.split('\n')[0]) if text.startswith('Locator:') else None
        self._asked += [asked.qid] if asked is not None else []
        self._publish(belief)

    def _on_reset(self, request, response):
        self.session.reset()
        self._asked = []
        response.success = True
        response.message = 'dialog state cleared' + ('' if self.session.map else
                                                     ' (no map yet)')
        self._pending.clear()
        return response

    # -- outputs ------------------------------------------------------------------------------

    def _publish(self, belief) -> None:
        with unless_shut_down(self.context):
            self._publish_outputs(belief)

    def _publish_outputs(self, belief) -> None:
        # The pose first: it is what a robot stack waits for. The latched outputs always go
        # out (a late subscriber gets them); the two images, volatile and the costliest to
        # build on a large map, only when someone listens.
        header = Header(frame_id=self.map_frame, stamp=self.get_clock().now().to_msg())
        grid = self.session.map
        self.pub_pose.publish(conversions.pose_stamped(header, belief.pose_xy))
        self.pub_pose_cov.publish(conversions.pose_with_covariance(
            header, belief.pose_xy, belief.covariance_xy))
        self.pub_hypotheses.publish(conversions.pose_array(header, belief.hypotheses))
        self.pub_grid.publish(conversions.belief_grid(header, belief.heatmap, grid))
        if self.pub_heatmap.get_subscription_count():
            self.pub_heatmap.publish(conversions.heatmap_image(header, belief.heatmap))
        if self.pub_overlay.get_subscription_count():
            self.pub_overlay.publish(conversions.overlay_image(header, grid.rgb, belief.heatmap))
        # Only for a listener: the first turn on a map reads every bank answer (seconds).
        if self.pub_question.get_subscription_count():
            key = (self._map_digest, id(self.session.waypoints_xy))
            if key != self._chooser_for:        # a new map or new waypoints: read the bank
                self.chooser.prepare()
                self._chooser_for = key
            self._suggestion = self.chooser.suggest(belief.probabilities, self._asked)
            self.pub_question.publish(String(data=self._suggestion.wording))

    def _publish_diagnostics(self) -> None:
        s = self.session
        status = DiagnosticStatus(name=f'{self.get_name()}: localizer',
                                  hardware_id=str(s.device))
        status.level = DiagnosticStatus.OK if s.map is not None else DiagnosticStatus.WARN
        status.message = 'localizing' if s.map is not None else 'waiting for a map'
        values = {'map_received': str(s.map is not None), 'turns_applied': self._turns_applied,
                  'turns_in_dialog': s.turns, 'turns_ignored': self._turns_ignored,
                  'turns_pending': len(self._pending),
                  'last_turn_latency_ms': f'{self._last_latency_s * 1000:.1f}',
                  'map_encode_ms': f'{s.map_encode_s * 1000:.1f}',
                  'model': f'{s.config.model.arch}-{s.config.model.mode}',
                  'checkpoint': s.checkpoint, 'device': str(s.device)}
        if self._suggestion is not None:
            values.update(suggested_question=self._suggestion.question.qid,
                          suggested_question_gain_nats=f'{self._suggestion.gain:.4f}',
                          suggest_ms=f'{self._suggestion.seconds * 1000:.1f}')
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        with unless_shut_down(self.context):
            self.pub_diagnostics.publish(msg)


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
    rclpy.init(args=args)
    node = None
    try:
        node = LocalizerNode()
        with unless_shut_down(node.context):
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (CheckpointError, FileNotFoundError) as e:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'cannot start: {e}')
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
