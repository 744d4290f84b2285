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

"""The localizer: a DiaLoc session over one map and one dialog, and map inputs; no ROS."""

# The model's choices, beside the defaults below (the model's package imports no torch).
from dialoc_ros.model import RUNTIMES, TEXT_PRECISIONS  # noqa: F401

# The rule that turns the belief into the pose, for the node, dialoc localize, bag replay and
# demo alike (one of dialoc_ros.data.scoring.DECODERS): change it here. Kept in this light module
# so that the CLI can show it without importing torch.
DEFAULT_DECODE = 'acc5'
# The text encoder's precision (dialoc_ros.model.text.TextEncoder) for the localizer session,
# the node and dialoc localize: change it here. 'int8' quantises the one-turn pass's attention
# and first feed-forward projection (smoothed); its Acc@5 was fp32's within a point, paired, on
# the fresh seeds 68 and 168 (docs/performance.md). Training always encodes in fp32, dialoc eval
# unless told (--text-precision). The choices (TEXT_PRECISIONS) are the model's.
DEFAULT_TEXT_PRECISION = 'int8'
# What runs a turn in the session and the node (one of the model's RUNTIMES): 'onnxruntime'
# (graphs exported from the model's step and the int8 text pass: dialoc_ros.model.step_onnx,
# text_onnx), 'torch', or 'auto', ONNX Runtime where it can be imported (a pinned dependency)
# and torch otherwise. dialoc eval's --text-runtime picks it for the text pass alone.
DEFAULT_RUNTIME = 'auto'
# What the question chooser scores by (dialoc_ros.localizer.choose.CRITERIA), picked on the
# seed-5 benchmark (docs/coop.md); here for the same reason.
DEFAULT_CRITERION = 'acc5'
# Where the chooser's answer model comes from (choose.ANSWER_SOURCES): 'map' reads the doors,
# window, corner or middle and room type from the map's parse and room reader, picked on the
# seed-5 benchmark (the thirty-fourth round of docs/selection-2026-12-16.md).
DEFAULT_ANSWERS = 'map'
# How the chooser scores an answer (choose.UPDATES): by the answer model's posterior alone
# ('answers'), or by where the model's own update puts the pose ('model' approximates that
# update, 'step' runs it); listed here for the CLI.
UPDATES = ('answers', 'model', 'step')
DEFAULT_UPDATE = 'answers'
# The belief the chooser scores its first question against (choose.STARTS): flat over the
# waypoints, or the model's own before any turn (where its training dialogs started).
STARTS = ('flat', 'model')
DEFAULT_START = 'flat'
# How many turns the chooser plans ahead (choose.QuestionChooser's horizon).
HORIZONS = (1, 2)
