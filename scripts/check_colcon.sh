#!/usr/bin/env bash
# Check the README's colcon route without a ROS 2 install: colcon (from PyPI, into a scratch
# folder) builds this checkout's HEAD in a scratch workspace with the venv's Python, as
# `colcon build` does on Jazzy with the system Python; then the package is resolved through
# ament_index from the sourced install space, the installed `localizer` is started with the
# installed parameters file, and it must load the bundled checkpoint from the install space.
#   scripts/check_colcon.sh [WORKSPACE]   (default: a new temporary folder; needs .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
py=$repo/.venv/bin/python
[ -x "$py" ] || { echo "scripts/check_colcon.sh: no .venv here; run scripts/install.sh first" >&2; exit 1; }
ws=${1:-$(mktemp -d)}
tools=$ws/colcon_tools
mkdir -p "$ws/src/dialoc_ros"
"$py" -m pip install -q --target "$tools" colcon-core colcon-ros colcon-python-setup-py \
  colcon-package-selection colcon-package-information colcon-defaults colcon-output \
  colcon-library-path colcon-cmake
git archive HEAD | tar -x -C "$ws/src/dialoc_ros"
cd "$ws"
PYTHONPATH=$tools "$py" -m colcon build --packages-select dialoc_ros
unset AMENT_PREFIX_PATH
# colcon's setup scripts read unset variables
set +u
# shellcheck disable=SC1091
. install/setup.sh
set -u
prefix=$("$py" -c 'from ament_index_python.packages import get_package_prefix as g; print(g("dialoc_ros"))')
exe=$prefix/lib/dialoc_ros/localizer
params=$prefix/share/dialoc_ros/config/localizer.yaml
[ -x "$exe" ] || { echo "no executable at $exe" >&2; exit 1; }
[ -f "$prefix/share/dialoc_ros/launch/localizer.launch.py" ] || { echo "no launch file" >&2; exit 1; }
log=$ws/localizer.log
timeout -s INT 60 "$exe" --ros-args --params-file "$params" >"$log" 2>&1 || true
if grep -q "loaded $prefix/.*dialoc_e_tiny_cpu.pt" "$log"; then
  echo "colcon route OK: $exe ran with $params and loaded the install space's checkpoint"
else
  echo "colcon route FAILED: the installed localizer did not load its checkpoint; log:" >&2
  cat "$log" >&2
  exit 1
fi
