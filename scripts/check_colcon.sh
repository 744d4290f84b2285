#!/usr/bin/env bash
# Check the README's colcon route without a ROS 2 install: colcon (from PyPI, into a scratch
# folder) builds this checkout's HEAD in a scratch workspace with the venv's Python, as
# `colcon build` does on Jazzy with the system Python; then the package is resolved through
# ament_index from the sourced install space, the installed `localizer` is started with the
# installed parameters file, and it must load the bundled checkpoint from the workspace. Both
# `colcon build` and `colcon build --symlink-install` (the route docs/ros.md shows) are run.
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
unset AMENT_PREFIX_PATH
for mode in copy symlink; do
  flags=(--build-base "build_$mode" --install-base "install_$mode")
  [ "$mode" = symlink ] && flags+=(--symlink-install)
  PYTHONPATH=$tools "$py" -m colcon build --packages-select dialoc_ros "${flags[@]}"
  (
    # colcon's setup scripts read unset variables
    set +u
    # shellcheck disable=SC1091
    . "install_$mode/setup.sh"
    set -u
    prefix=$("$py" -c 'from ament_index_python.packages import get_package_prefix as g
print(g("dialoc_ros"))')
    exe=$prefix/lib/dialoc_ros/localizer
    params=$prefix/share/dialoc_ros/config/localizer.yaml
    [ "$prefix" = "$ws/install_$mode/dialoc_ros" ] || { echo "$mode: ament_index gave $prefix" >&2; exit 1; }
    [ -x "$exe" ] || { echo "$mode: no executable at $exe" >&2; exit 1; }
    [ -f "$prefix/share/dialoc_ros/launch/localizer.launch.py" ] || { echo "$mode: no launch file" >&2; exit 1; }
    log=$ws/localizer_$mode.log
    timeout -s INT 60 "$exe" --ros-args --params-file "$params" >"$log" 2>&1 || true
    if grep -q "loaded $ws/.*dialoc_e_tiny_cpu.pt" "$log"; then
      echo "colcon route OK ($mode): $exe ran with $params and loaded the workspace's checkpoint"
    else
      echo "colcon route FAILED ($mode): the installed localizer did not load its checkpoint; log:" >&2
      cat "$log" >&2
      exit 1
    fi
  )
done
