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

"""The suggested question in the node (topic, diagnostics) and in ``dialoc localize``."""

import io
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from dialoc_ros.data.way import WayDataset
from dialoc_ros.localizer.questions import bank
from dialoc_ros.localizer.terminal import localize
import numpy as np
from std_msgs.msg import String
from test_node import Graph, occupancy_grid


def _listen(graph, topic, kind):
    received = []
    graph.probe.create_subscription(kind, topic, received.append, 10)
    return received


def test_a_suggested_question_after_every_turn(tiny_checkpoint):
    """Check one bank question per turn, never the one just asked, and its gain."""
    graph = Graph(tiny_checkpoint)
    try:
        questions = _listen(graph, '/dialoc_localizer/suggested_question', String)
        diagnostics = _listen(graph, '/diagnostics', DiagnosticArray)
        # 40 m x 20 m: in the default 6 m x 4 m room no question can help (none is suggested).
        graph.map_pub.publish(occupancy_grid(400, 200, 0.1))
        assert graph.wait(lambda: graph.node.session.map is not None)
        graph.node.chooser.warm()       # what the first suggestion costs once per process
        # An untrained model's gains are noise, often all 0: fixed, distinct ones make the best
        # question the same every turn unless it was asked (what is checked here).
        fixed = np.arange(len(graph.node.chooser.questions), 0, -1, dtype=float)
        graph.node.chooser.scores = lambda belief: fixed.copy()
        assert graph.wait(lambda: graph.node.pub_question.get_subscription_count() > 0)
        wordings = {w: q.qid for q in bank() for w in q.wordings}
        graph.say('Locator: what kind of room is it?\nObserver: a kitchen')
        assert graph.wait(lambda: len(questions) == 1, 30.0)
        assert wordings[questions[0].data] != 'type'
        first = wordings[questions[0].data]
        graph.say(f'Locator: {questions[0].data}\nObserver: i see a red sofa')
        assert graph.wait(lambda: len(questions) == 2)
        assert wordings[questions[1].data] not in ('type', first)
        graph.node._publish_diagnostics()

        def latest():
            return [{kv.key: kv.value for s in d.status for kv in s.values}
                    for d in diagnostics if d.status]

        assert graph.wait(lambda: any(v.get('suggested_question') == wordings[
            questions[1].data] for v in latest()))
        values = next(v for v in latest() if 'suggested_question_gain' in v)
        assert float(values['suggested_question_gain']) >= 0.0
        assert values['suggested_question_criterion'] == 'acc5'
    finally:
        graph.close()


def test_the_bank_is_read_between_turns_and_before_the_first(tiny_checkpoint):
    """Check a new map's bank is read in idle time, turns answered while it is being read."""
    graph = Graph(tiny_checkpoint)
    try:
        questions = _listen(graph, '/dialoc_localizer/suggested_question', String)
        assert graph.wait(lambda: graph.node.pub_question.get_subscription_count() > 0)
        graph.map_pub.publish(occupancy_grid(400, 200, 0.1))
        # Read before any turn, unasked:
        assert graph.wait(lambda: graph.node._prepared('') is not None, 60.0)
        assert questions == []
        # Another map, whose reading goes on (slices of 10 ms) until the test lets it end.
        real, gate, slices = graph.node.chooser.preparing, threading.Event(), []

        def held():
            while not gate.is_set():
                slices.append(1)
                time.sleep(0.01)
                yield
            yield from real()
        graph.node.chooser.preparing = held
        graph.map_pub.publish(occupancy_grid(300, 200, 0.1))
        assert graph.wait(lambda: len(slices) > 0)
        graph.say('Observer: a kitchen')             # answered while the bank is read
        graph.say('Observer: a red sofa')
        assert graph.node._prepared('') is None and questions == []
        before = len(slices)
        gate.set()
        assert graph.wait(lambda: len(questions) == 1, 60.0)   # for the latest belief
        assert len(slices) >= before and graph.node._waiting is None
        assert graph.node._prepared('') is not None
        graph.say('Observer: a bed')
        assert graph.wait(lambda: len(questions) == 2)    # no reading again for this map
    finally:
        graph.close()


def test_the_bank_is_read_once_the_wait_for_waypoints_is_over(tiny_checkpoint):
    """Check a map whose waypoints never come has its bank read when the wait ends, unasked."""
    graph = Graph(tiny_checkpoint, waypoints_wait_s=0.5)      # the probe offers waypoints
    try:
        _listen(graph, '/dialoc_localizer/suggested_question', String)
        assert graph.wait(lambda: graph.node.pub_question.get_subscription_count() > 0)
        graph.map_pub.publish(occupancy_grid(400, 200, 0.1))
        assert graph.wait(lambda: graph.node._prepared('') is not None, 60.0)
        assert graph.node._hold_until is None and graph.node.session.turns == 0
    finally:
        graph.close()


def test_no_question_work_without_a_listener(tiny_checkpoint):
    """Check the node reads no bank answers while nobody subscribes to the question."""
    graph = Graph(tiny_checkpoint)
    try:
        graph.map_pub.publish(occupancy_grid())
        assert graph.wait(lambda: graph.node.session.map is not None)
        graph.say('Observer: a kitchen')
        assert graph.node.chooser.answer_model is None and graph.node._suggestion is None
    finally:
        graph.close()


def test_localize_prints_the_next_question(tiny_synth, tiny_checkpoint, tmp_path):
    """Check dialoc localize prints a bank question after each turn."""
    scan = WayDataset(tiny_synth).scans[0]
    echo = io.StringIO()
    turns = io.StringIO('Locator: which room are you in?\\nObserver: a bedroom\nObserver: a bed\n')
    assert localize(tiny_synth / 'floorplans' / 'floor_0' / f'{scan}_0.png', turns,
                    tmp_path / 'out', checkpoint=str(tiny_checkpoint), echo=echo) == 2
    lines = [line for line in echo.getvalue().splitlines() if 'next question:' in line]
    wordings = {w for q in bank() for w in q.wordings}
    assert len(lines) == 2
    assert all(line.split('next question: ')[1].split(' (expected gain')[0] in wordings
               for line in lines)
