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

"""The model layer: DiaLoc, LingUNet baselines, losses, training, evaluation; torch, no rclpy."""

# The text encoder's precisions (dialoc_ros.model.text.TextEncoder) and what can run a turn's
# text pass and step (dialoc_ros.model.ort_graphs.resolve_runtime): here, in a module without
# torch, for the localizer's defaults and the CLI.
TEXT_PRECISIONS = ('fp32', 'int8')
RUNTIMES = ('auto', 'onnxruntime', 'torch')
