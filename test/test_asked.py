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


"""Questions asked or answered are not suggested again; none is when none would help."""

from types import SimpleNamespace

from diagnostic_msgs.msg import DiagnosticArray
from dialoc_ros.localizer.asked import DialogQuestions, MIN_GAIN, next_question, question_of
from dialoc_ros.localizer.questions import bank
import numpy as np
from std_msgs.msg import String
from test_node import Graph, occupancy_grid


def test_a_locator_message_maps_to_its_question_by_wording_or_intent():
    """Check bank wordings, a greeting before one, other wordings, and no question."""
    cases = {'Locator: hi! what do you see around you?': 'open',
             'Locator: Hello there. Is there a window near you?': 'window',
             'Locator: ok. which room are you in right now?': 'type',
             'Locator: are you standing in a corner?': 'position',
             'Locator: can you see a piano anywhere near you?': 'has:piano',
             'Locator: thanks, got it.': None}
    for text, qid in cases.items():
        q = question_of(text)
        assert (q.qid if q else None) == qid, text


def test_a_dialog_records_what_it_asked_and_answered():
    """Check asked questions, an unprompted description, and an answer to the suggestion."""
    d = DialogQuestions()
    d.observe('Observer: i am next to a red sofa')          # nobody asked: the open question
    assert d.done == ['open', 'has:sofa']                   # and the sofa is said
    d.observe('Observer: two doors', suggested='doors')     # the answer to the suggestion
    d.observe('Locator: what kind of room is it?\nObserver: a kitchen')
    d.observe('Locator: is there a window near you?')       # asked, not yet answered
    assert d.asked == ['type', 'window'] and d.answered == ['open', 'has:sofa', 'doors', 'type']
    assert d.done == ['type', 'window', 'open', 'has:sofa', 'doors']
    d.reset()
    assert d.done == []


def test_what_the_observer_says_unasked_answers_its_question():
    """Check a described window, door count, corner, room type or furniture is not asked."""
    from dialoc_ros.localizer.asked import answered_by

    assert answered_by('Observer: I am in a bedroom with a bed and a window.') == [
        'type', 'window', 'has:bed']
    assert answered_by('there are two doors.') == ['doors']
    assert answered_by('I see a door') == []                # not a count
    assert answered_by('no windows here, I am in the corner by the washing machine') == [
        'window', 'position', 'has:washing machine']
    assert answered_by('a kitchen with three wooden doors and two sofas') == [
        'type', 'doors', 'has:sofa']
    assert answered_by('nothing much, a grey wall') == []
    d = DialogQuestions()
    d.observe('Observer: a bathroom, one door, a window over the bathtub')
    assert d.done == ['open', 'type', 'window', 'doors', 'has:bathtub']


def test_a_question_gaining_under_a_hundredth_is_not_suggested():
    """Check next_question says none for a gain of 0.005 (printed 0.00 before) and one at 0.02."""
    questions = bank()

    def chooser(gain):
        best = SimpleNamespace(question=questions[1], gain=gain)
        return SimpleNamespace(questions=questions, suggest=lambda probabilities, done: best)

    assert MIN_GAIN == 0.01
    none, why = next_question(chooser(0.005), None, [])
    assert none is None and why.startswith('no question is expected to help')
    assert f'gains 0.0050, under {MIN_GAIN:g}' in why
    some, why = next_question(chooser(0.02), None, [])
    assert some.gain == 0.02 and why == ''


def test_the_node_suggests_each_question_once_and_none_when_none_helps(tiny_checkpoint):
    """Check answers typed alone count for the suggestion; an empty one when none helps."""
    graph = Graph(tiny_checkpoint)
    try:
        questions, diagnostics = [], []
        graph.probe.create_subscription(String, '/dialoc_localizer/suggested_question',
                                        questions.append, 10)
        graph.probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        graph.map_pub.publish(occupancy_grid(400, 200, 0.1))            # 40 m x 20 m
        assert graph.wait(lambda: graph.node.session.map is not None)
        graph.node.chooser.warm()
        # The gains of an untrained model are noise: fixed, distinct ones (the bank's order
        # reversed) make the best question the same every turn unless it is excluded.
        chooser = graph.node.chooser
        fixed = np.arange(len(chooser.questions), 0, -1, dtype=float)
        chooser.scores = lambda belief: fixed.copy()
        assert graph.wait(lambda: graph.node.pub_question.get_subscription_count() > 0)
        qid = {w: q.qid for q in bank() for w in q.wordings}
        turns = ['Observer: i am next to a red sofa', 'Observer: yes', 'Observer: no',
                 'Locator: do you see any windows?\nObserver: a kitchen, no windows']
        for n, turn in enumerate(turns, 1):
            graph.say(turn)
            assert graph.wait(lambda: len(questions) == n, 60.0)
        suggested = [qid[m.data] for m in questions]
        assert 'open' not in suggested and 'window' not in suggested[3:]
        assert len(set(suggested)) == len(suggested), suggested       # never the same twice
        # A room 6 m x 4 m: every waypoint is within 5 m of the pose, so no answer can add
        # belief there (the acc5 criterion).
        del chooser.scores                      # the real gains from here on
        graph.map_pub.publish(occupancy_grid())
        assert graph.wait(lambda: graph.node.session.turns == 0)
        graph.say('Observer: a fridge')
        assert graph.wait(lambda: len(questions) == 5, 60.0)
        assert questions[-1].data == ''
        graph.node._publish_diagnostics()

        def none_said():
            return any(kv.key == 'suggested_question_none' and 'expected to help' in kv.value
                       for d in diagnostics for s in d.status for kv in s.values)

        assert graph.wait(none_said)
    finally:
        graph.close()
