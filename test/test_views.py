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

"""The shipped RViz config and Foxglove layout name only what a real node offers; installed."""

from __future__ import annotations

from dataclasses import dataclass
import json
import os
from pathlib import Path
import runpy
import time
from typing import Any

from dialoc_ros.ros.bags import message_class
from dialoc_ros.ros.localizer_node import LocalizerNode, NODE_NAME
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
import yaml

ROOT = Path(__file__).resolve().parents[1]
RVIZ = ROOT / 'config' / 'localizer.rviz'
FOXGLOVE = ROOT / 'config' / 'localizer_foxglove.json'
DOMAIN = 40 + os.getpid() % 150
NS = f'/{NODE_NAME}'
# What each RViz class with a topic reads or writes (rviz_default_plugins, Jazzy).
RVIZ_TYPES = {
    'rviz_default_plugins/Map': 'nav_msgs/msg/OccupancyGrid',
    'rviz_default_plugins/Image': 'sensor_msgs/msg/Image',
    'rviz_default_plugins/Pose': 'geometry_msgs/msg/PoseStamped',
    'rviz_default_plugins/PoseArray': 'geometry_msgs/msg/PoseArray',
    'rviz_default_plugins/PoseWithCovariance': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    'rviz_default_plugins/SetInitialPose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
}
# The one-floor views: what each must show (and, for Foxglove, send).
RVIZ_NEEDS = {'/map', f'{NS}/belief_grid', f'{NS}/heatmap_overlay', f'{NS}/pose',
              f'{NS}/hypotheses', f'{NS}/pose_with_covariance'}
FOXGLOVE_NEEDS = RVIZ_NEEDS | {f'{NS}/confidence', f'{NS}/suggested_question', '/dialog'}


@dataclass
class Use:
    """One topic or service a view names, with what the view expects of it."""

    where: str                      # the display, tool or panel that names it
    name: str                       # absolute topic or service name
    service: bool = False
    msg_type: str | None = None     # the message (or service) type the view expects
    fields: tuple[str, ...] = ()    # a message path's fields (Plot, RawMessages)
    transient_local: bool = False   # the view subscribes transient_local


@dataclass
class NodeGraph:
    """What the node offers: topic -> types for its publishers and subscriptions, services."""

    publishers: dict[str, list[str]]
    subscriptions: dict[str, list[str]]
    services: dict[str, list[str]]
    transient_local: set[str]       # published topics offered transient_local


def _strings(value: Any):
    """Yield every string in a parsed document, dictionary keys included."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _strings(key)
            yield from _strings(item)
    elif isinstance(value, list):
        for item in value:
            yield from _strings(item)
    elif isinstance(value, str):
        yield value


def rviz_uses(doc: dict) -> list[Use]:
    """Every topic of the displays and tools of an RViz config (its ``* Topic`` properties)."""
    uses: list[Use] = []

    def walk(value: Any, where: str, cls: str) -> None:
        if isinstance(value, list):
            for item in value:
                walk(item, where, cls)
        if not isinstance(value, dict):
            return
        cls = value.get('Class', cls)
        where = f'{where}/{value.get("Name", cls)}' if 'Class' in value else where
        for key, item in value.items():
            if key.endswith('Topic') and isinstance(item, dict):
                uses.append(Use(f'{where} ({key})', item['Value'], msg_type=RVIZ_TYPES.get(cls),
                                transient_local=item.get('Durability Policy') ==
                                'Transient Local'))
            else:
                walk(item, where, cls)

    manager = doc['Visualization Manager']
    walk(manager, 'rviz', '')
    named = {u.name for u in uses}
    # A name outside a Topic property would go unchecked: there is none.
    stray = {s for s in _strings(manager) if s.startswith('/') and s not in named}
    assert not stray, f'{RVIZ.name}: names outside a Topic property: {sorted(stray)}'
    return uses


def _message_path(path: str) -> tuple[str, tuple[str, ...]]:
    """Split a Foxglove message path ``/topic.field.sub`` into the topic and its fields."""
    topic, *fields = path.split('.')
    return topic, tuple(f.split('[')[0] for f in fields)


def foxglove_uses(doc: dict) -> list[Use]:
    """Every topic and service that the panels of a Foxglove layout name."""
    uses: list[Use] = []
    for panel, config in doc['configById'].items():
        kind = panel.split('!')[0]
        if kind == '3D':
            uses += [Use(f'{panel} topics', t) for t in config.get('topics', {})]
            estimate = config.get('publish', {}).get('poseEstimateTopic')
            if estimate:
                uses.append(Use(f'{panel} publish', estimate,
                                msg_type='geometry_msgs/msg/PoseWithCovarianceStamped'))
        elif kind == 'Image':
            uses.append(Use(panel, config['imageMode']['imageTopic'],
                            msg_type='sensor_msgs/msg/Image'))
        elif kind == 'Plot':
            for p in config['paths']:
                topic, fields = _message_path(p['value'])
                uses.append(Use(panel, topic, fields=fields))
        elif kind == 'RawMessages':
            topic, fields = _message_path(config['topicPath'])
            uses.append(Use(panel, topic, fields=fields))
        elif kind == 'Publish':
            uses.append(Use(panel, config['topicName'], msg_type=config['datatype']))
        elif kind == 'CallService':
            uses.append(Use(panel, config['serviceName'], service=True,
                            msg_type='std_srvs/srv/Trigger'))
    named = {u.name for u in uses}
    stray = {s for s in _strings(doc['configById'])
             if s.startswith('/') and _message_path(s)[0] not in named}
    assert not stray, f'{FOXGLOVE.name}: names no panel rule reads: {sorted(stray)}'
    return uses


def problems(uses: list[Use], graph: NodeGraph) -> list[str]:
    """Say, one line each, where a view names what the node does not offer."""
    out = []
    for u in uses:
        if u.service:
            types = graph.services.get(u.name)
            if types is None:
                out.append(f'{u.where}: service {u.name} is not one the node offers')
            elif u.msg_type not in types:
                out.append(f'{u.where}: service {u.name} is {types}, the view calls {u.msg_type}')
            continue
        types = graph.publishers.get(u.name, []) + graph.subscriptions.get(u.name, [])
        if not types:
            out.append(f'{u.where}: topic {u.name} is neither published nor subscribed by '
                       f'{NODE_NAME}')
            continue
        if u.msg_type is not None and u.msg_type not in types:
            out.append(f'{u.where}: topic {u.name} is {types}, the view expects {u.msg_type}')
        if u.transient_local and u.name in graph.publishers and \
                u.name not in graph.transient_local:
            out.append(f'{u.where}: {u.name} is published volatile; a transient_local '
                       'subscription gets nothing from it')
        if u.fields:
            msg = message_class(types[0])
            for field in u.fields:
                kinds = msg.get_fields_and_field_types()
                if field not in kinds:
                    out.append(f'{u.where}: {types[0]} has no field {field!r} ({u.name})')
                    break
                nested = kinds[field].removeprefix('sequence<').split('>')[0]
                if '/' not in nested:
                    break
                msg = message_class(nested.replace('/', '/msg/', 1))
    return out


@pytest.fixture(scope='module')
def graph(tiny_checkpoint) -> NodeGraph:
    """Start a real localizer in a private context and read its entities off the ROS graph."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = LocalizerNode(context=context, parameter_overrides=[
        Parameter('checkpoint', value=str(tiny_checkpoint))])
    try:
        own = {p.topic_name for p in node.publishers}
        end = time.monotonic() + 10.0
        while True:                # the graph lists the node's own entities at once, or soon
            publishers = dict(node.get_publisher_names_and_types_by_node(NODE_NAME, '/'))
            if own <= set(publishers) or time.monotonic() > end:
                break
            time.sleep(0.05)
        transient_local = {
            topic for topic in publishers for info in node.get_publishers_info_by_topic(topic)
            if info.node_name == NODE_NAME
            and info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL}
        yield NodeGraph(
            publishers=publishers,
            subscriptions=dict(node.get_subscriber_names_and_types_by_node(NODE_NAME, '/')),
            services=dict(node.get_service_names_and_types_by_node(NODE_NAME, '/')),
            transient_local=transient_local)
    finally:
        node.destroy_node()
        context.try_shutdown()


def test_rviz_config_names_only_what_the_node_offers(graph):
    """Check every RViz display and tool topic is the node's, with its type and QoS."""
    doc = yaml.safe_load(RVIZ.read_text())
    assert doc['Visualization Manager']['Global Options']['Fixed Frame'] == 'map'
    uses = rviz_uses(doc)
    unknown = [u.where for u in uses if u.msg_type is None]
    assert not unknown, f'RViz classes without a known message type: {unknown}'
    assert not problems(uses, graph), '\n'.join(problems(uses, graph))
    assert RVIZ_NEEDS <= {u.name for u in uses}, RVIZ_NEEDS - {u.name for u in uses}
    tools = [t['Class'] for t in doc['Visualization Manager']['Tools']]
    assert 'rviz_default_plugins/SetInitialPose' in tools
    costmap = [d for d in doc['Visualization Manager']['Displays']
               if d['Topic']['Value'] == f'{NS}/belief_grid']
    assert costmap[0]['Color Scheme'] == 'costmap'


def test_foxglove_layout_names_only_what_the_node_offers(graph):
    """Check every Foxglove panel's topic or service is the node's, with its type and fields."""
    doc = json.loads(FOXGLOVE.read_text())
    assert {'configById', 'layout', 'globalVariables', 'userNodes'} <= set(doc)
    panels = set()

    def leaves(node: Any) -> None:
        if isinstance(node, dict):
            leaves(node['first'])
            leaves(node['second'])
        else:
            panels.add(node)

    leaves(doc['layout'])
    assert panels == set(doc['configById']), 'the layout tree and configById differ'
    uses = foxglove_uses(doc)
    assert not problems(uses, graph), '\n'.join(problems(uses, graph))
    assert FOXGLOVE_NEEDS <= {u.name for u in uses}, FOXGLOVE_NEEDS - {u.name for u in uses}
    publish = doc['configById']['Publish!dialog']
    assert 'data' in json.loads(publish['value'])


def test_a_renamed_topic_is_reported(graph):
    """Check the comparison fails on a name, type, field or QoS the node does not have."""
    wrong = [Use('a', f'{NS}/posee'), Use('b', f'{NS}/pose', msg_type='sensor_msgs/msg/Image'),
             Use('c', f'{NS}/confidence', fields=('value',)),
             Use('d', f'{NS}/heatmap_overlay', transient_local=True),
             Use('e', f'{NS}/rest', service=True, msg_type='std_srvs/srv/Trigger')]
    found = problems(wrong, graph)
    assert [line.split(':')[0] for line in found] == ['a', 'b', 'c', 'd', 'e'], found
    assert not problems([Use('f', f'{NS}/pose_with_covariance', fields=('pose', 'pose'))],
                        graph)


def test_both_views_are_installed_with_the_package(monkeypatch):
    """Check setup.py's data_files put both views in share/dialoc_ros/config."""
    import setuptools

    captured: dict[str, Any] = {}
    monkeypatch.setattr(setuptools, 'setup', lambda **kw: captured.update(kw))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(ROOT / 'setup.py'))
    installed = {f for target, files in captured['data_files']
                 if target == 'share/dialoc_ros/config' for f in files}
    for path in (RVIZ, FOXGLOVE):
        assert str(path.relative_to(ROOT)) in installed, f'{path.name} not in data_files'
