#!/usr/bin/env bash
# Build the ROS 2 interface packages of msg_defs/ with CMake and install them
# INTO a virtual environment whose ROS 2 Jazzy comes from the PyPI wheels
# (requirements-ros.txt). `make venv` calls this; run it by hand to rebuild
# the messages without colcon:
#
#     scripts/build_msgs.sh .venv [build-root]     (default msg_defs/build: one folder per package)
#
# - msg_defs/tf2_msgs (TFMessage, upstream's definition): only where the
#   venv's python cannot `import tf2_msgs` (the wheels do not include it) or
#   where the tf2_msgs it imports is this one (a rebuild). Where a ROS install
#   provides tf2_msgs it is never built (COLCON_IGNORE keeps colcon off it too).
# - msg_defs/mixed_coord_msgs: always.
#
# The venv is the ROS prefix: AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH point
# at it and its bin/ comes first on PATH (so its python3, and the cmake wheel
# where the Makefile had to install one, are the ones found). Installing into
# the venv itself needs no environment at run time: the wheels' bootstrap
# .pth already puts the venv's lib/ on the library path.
#
# Needs cmake >= 3.22 (on PATH or in the venv), make, a C and a C++
# compiler, and the Python headers of the venv's interpreter (the generated
# Python bindings are C extensions). With a full ROS 2 install, build
# msg_defs/mixed_coord_msgs with colcon instead.
set -euo pipefail

usage() {
    echo "usage: $0 VENV [BUILD_ROOT]" >&2
    exit 2
}
[[ $# -ge 1 && $# -le 2 ]] || usage

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$(cd "$1" && pwd)
build_root=${2:-"$repo_root/msg_defs/build"}
python="$venv/bin/python3"

die() {
    echo "build_msgs.sh: $*" >&2
    exit 1
}

[[ -x "$python" ]] || die "$python not found: create the venv first (make venv)"

export PATH="$venv/bin:$PATH"
export AMENT_PREFIX_PATH="$venv"
export CMAKE_PREFIX_PATH="$venv"

command -v cmake >/dev/null || die "cmake not found (the Makefile installs the cmake wheel into the venv when it is missing)"
command -v make >/dev/null || die "make not found"
command -v cc >/dev/null || command -v gcc >/dev/null || die "no C compiler (cc/gcc) found"
command -v c++ >/dev/null || command -v g++ >/dev/null || die "no C++ compiler (c++/g++) found"
"$python" - <<'PY' || die "Python.h of $python not found: install the Python development headers (e.g. python3-dev)"
import os, sys, sysconfig
sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))
PY
"$python" -c "import numpy, rosidl_generator_py" 2>/dev/null \
    || die "numpy or the rosidl wheels are missing from $venv (pip install -r requirements-ros.txt)"

jobs=$(getconf _NPROCESSORS_ONLN 2>/dev/null || echo 2)

# build_package NAME: configure, build and install msg_defs/NAME into the venv.
build_package() {
    local name=$1
    local src_dir="$repo_root/msg_defs/$name" build_dir="$build_root/$name"
    # A build tree configured for another prefix or interpreter would install
    # into the wrong place: start it afresh then.
    local cache="$build_dir/CMakeCache.txt"
    if [[ -f "$cache" ]]; then
        if [[ "$(sed -n "s/^CMAKE_INSTALL_PREFIX:[A-Z]*=//p" "$cache")" != "$venv" \
              || "$(sed -n "s/^Python3_EXECUTABLE:[A-Z]*=//p" "$cache")" != "$python" ]]; then
            echo "build_msgs.sh: $build_dir was configured for another venv; removing it"
            rm -rf "$build_dir"
        fi
    fi
    cmake -S "$src_dir" -B "$build_dir" -G "Unix Makefiles" \
        -DCMAKE_BUILD_TYPE=Release \
        -DCMAKE_INSTALL_PREFIX="$venv" \
        -DPython3_EXECUTABLE="$python" \
        -DBUILD_TESTING=OFF
    cmake --build "$build_dir" -j "$jobs"
    cmake --install "$build_dir"
}

# tf2_msgs: ours is recognised by the description line of its package.xml.
ours_marker="mixed_coord's scripts/build_msgs.sh"
tf2_where=$(cd / && "$python" -c "import os, tf2_msgs; print(os.path.dirname(tf2_msgs.__file__))" 2>/dev/null || true)
if [[ -z "$tf2_where" ]] || { [[ "$tf2_where" == "$venv"/* ]] \
        && grep -qs "$ours_marker" "$venv/share/tf2_msgs/package.xml"; }; then
    echo "build_msgs.sh: building msg_defs/tf2_msgs (TFMessage) into $venv"
    build_package tf2_msgs
    (cd / && "$python" -c "from tf2_msgs.msg import TFMessage") \
        || die "tf2_msgs was installed into $venv but does not import"
else
    echo "build_msgs.sh: tf2_msgs is provided by $tf2_where; not building msg_defs/tf2_msgs"
fi

build_package mixed_coord_msgs
# The build is only done when a fresh interpreter can use it.
(cd / && "$python" -c "from mixed_coord_msgs.msg import TrackingError, FormationMetrics, StepDone, LinkStats, SampleRecord") \
    || die "mixed_coord_msgs was installed into $venv but does not import"
echo "build_msgs.sh: mixed_coord_msgs installed into $venv"
