#!/usr/bin/env bash
# Idempotent set-up of VPG-ROS on a fresh machine: venv on Python 3.11, pinned wheels,
# the fix of the ROS wheels' CMake paths, the build of vpg_interfaces (and of the upstream interface
# subsets ur_dashboard_msgs and control_msgs), our Python packages.
# Each step is skipped when its inputs have not changed since it last succeeded.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMPS="$VENV/.vpg-stamps"
BUILD="$ROOT/build/vpg_interfaces"
PY_PACKAGES=(vpg_perception vpg_sim_bridge vpg_policy vpg_executor vpg_bringup)

say() { echo "[setup] $*"; }
fail() { echo "[setup] ERROR: $*" >&2; exit 1; }
digest() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }
stamp_ok() { [[ -f "$STAMPS/$1" && "$(cat "$STAMPS/$1")" == "$2" ]]; }
stamp_set() { mkdir -p "$STAMPS"; echo "$2" > "$STAMPS/$1"; }

find_python() {
  for candidate in "${VPG_PYTHON:-}" python3.11 python3; do
    [[ -n "$candidate" ]] || continue
    if command -v "$candidate" >/dev/null 2>&1 &&
       "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      command -v "$candidate"; return 0
    fi
  done
  return 1
}

if [[ ! -x "$VENV/bin/python" ]]; then
  PYTHON="$(find_python)" || fail "Python 3.11 not found (pybullet 3.2.7 has no wheel for 3.12+).
  Install it (Debian: apt-get install python3.11 python3.11-venv; or pyenv install 3.11) or point VPG_PYTHON at it."
  "$PYTHON" -c 'import venv, ensurepip' 2>/dev/null || fail "$PYTHON lacks venv/ensurepip: apt-get install python3.11-venv"
  say "creating virtual environment $VENV with $PYTHON"
  "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' ||
  fail "$VENV is not Python 3.11: remove it (rm -rf .venv) and run make setup again"

REQ_DIGEST="$(digest "$ROOT/requirements.txt")"
if ! stamp_ok requirements "$REQ_DIGEST"; then
  say "installing pinned wheels from requirements.txt (a few minutes on first run)"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$ROOT/requirements.txt" ||
    fail "pip could not install requirements.txt. Check the network to PyPI (pip config list shows the index) and retry: make setup"
  stamp_set requirements "$REQ_DIGEST"
else
  say "wheels up to date"
fi

IFACE_DIGEST="$(digest "$ROOT"/src/vpg_interfaces/{CMakeLists.txt,package.xml} "$ROOT"/src/vpg_interfaces/{msg,srv,action}/*)-$REQ_DIGEST"
if ! stamp_ok interfaces "$IFACE_DIGEST"; then
  command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 ||
    fail "no C compiler: vpg_interfaces builds C type support. Install one (Debian: apt-get install build-essential)"
  command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 ||
    fail "no C++ compiler: install one (Debian: apt-get install build-essential)"
  "$VENV/bin/python" "$ROOT/scripts/fix_wheel_cmake_paths.py"
  say "building vpg_interfaces into the venv"
  rm -rf "$BUILD"; mkdir -p "$BUILD"
  export AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
  if ! ( cd "$BUILD" &&
         cmake "$ROOT/src/vpg_interfaces" -DCMAKE_INSTALL_PREFIX="$VENV" -DBUILD_TESTING=OFF \
               -DPython3_EXECUTABLE="$VENV/bin/python" > "$BUILD/configure.log" 2>&1 &&
         cmake --build . -j "$(nproc)" > "$BUILD/build.log" 2>&1 &&
         cmake --install . > "$BUILD/install.log" 2>&1 ); then
    tail -n 30 "$BUILD"/*.log >&2
    fail "building vpg_interfaces failed; the logs are in $BUILD"
  fi
  "$VENV/bin/python" -c 'from vpg_interfaces.msg import Heightmap' ||
    fail "vpg_interfaces built but does not import; see $BUILD/*.log"
  stamp_set interfaces "$IFACE_DIGEST"
else
  say "vpg_interfaces up to date"
fi

# The UR driver's RobotMode/SafetyMode (src/ur_dashboard_msgs/README.md): not on PyPI, built the same way.
UR_MSGS_BUILD="$ROOT/build/ur_dashboard_msgs"
UR_MSGS_DIGEST="$(digest "$ROOT"/src/ur_dashboard_msgs/{CMakeLists.txt,package.xml} "$ROOT"/src/ur_dashboard_msgs/msg/*)-$REQ_DIGEST"
if ! stamp_ok ur_dashboard_msgs "$UR_MSGS_DIGEST"; then
  command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 ||
    fail "no C compiler: ur_dashboard_msgs builds C type support. Install one (Debian: apt-get install build-essential)"
  command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 ||
    fail "no C++ compiler: install one (Debian: apt-get install build-essential)"
  "$VENV/bin/python" "$ROOT/scripts/fix_wheel_cmake_paths.py"
  say "building ur_dashboard_msgs into the venv"
  rm -rf "$UR_MSGS_BUILD"; mkdir -p "$UR_MSGS_BUILD"
  export AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
  if ! ( cd "$UR_MSGS_BUILD" &&
         cmake "$ROOT/src/ur_dashboard_msgs" -DCMAKE_INSTALL_PREFIX="$VENV" -DBUILD_TESTING=OFF \
               -DPython3_EXECUTABLE="$VENV/bin/python" > "$UR_MSGS_BUILD/configure.log" 2>&1 &&
         cmake --build . -j "$(nproc)" > "$UR_MSGS_BUILD/build.log" 2>&1 &&
         cmake --install . > "$UR_MSGS_BUILD/install.log" 2>&1 ); then
    tail -n 30 "$UR_MSGS_BUILD"/*.log >&2
    fail "building ur_dashboard_msgs failed; the logs are in $UR_MSGS_BUILD"
  fi
  "$VENV/bin/python" -c 'from ur_dashboard_msgs.msg import RobotMode, SafetyMode' ||
    fail "ur_dashboard_msgs built but does not import; see $UR_MSGS_BUILD/*.log"
  stamp_set ur_dashboard_msgs "$UR_MSGS_DIGEST"
else
  say "ur_dashboard_msgs up to date"
fi

# control_msgs' FollowJointTrajectory and ParallelGripperCommand (src/control_msgs/README.md): not on
# PyPI, built the same way.
CTRL_MSGS_BUILD="$ROOT/build/control_msgs"
CTRL_MSGS_DIGEST="$(digest "$ROOT"/src/control_msgs/{CMakeLists.txt,package.xml} "$ROOT"/src/control_msgs/{msg,action}/*)-$REQ_DIGEST"
if ! stamp_ok control_msgs "$CTRL_MSGS_DIGEST"; then
  command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 ||
    fail "no C compiler: control_msgs builds C type support. Install one (Debian: apt-get install build-essential)"
  command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 ||
    fail "no C++ compiler: install one (Debian: apt-get install build-essential)"
  "$VENV/bin/python" "$ROOT/scripts/fix_wheel_cmake_paths.py"
  say "building control_msgs into the venv"
  rm -rf "$CTRL_MSGS_BUILD"; mkdir -p "$CTRL_MSGS_BUILD"
  export AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
  if ! ( cd "$CTRL_MSGS_BUILD" &&
         cmake "$ROOT/src/control_msgs" -DCMAKE_INSTALL_PREFIX="$VENV" -DBUILD_TESTING=OFF \
               -DPython3_EXECUTABLE="$VENV/bin/python" > "$CTRL_MSGS_BUILD/configure.log" 2>&1 &&
         cmake --build . -j "$(nproc)" > "$CTRL_MSGS_BUILD/build.log" 2>&1 &&
         cmake --install . > "$CTRL_MSGS_BUILD/install.log" 2>&1 ); then
    tail -n 30 "$CTRL_MSGS_BUILD"/*.log >&2
    fail "building control_msgs failed; the logs are in $CTRL_MSGS_BUILD"
  fi
  "$VENV/bin/python" -c 'from control_msgs.action import FollowJointTrajectory, ParallelGripperCommand' ||
    fail "control_msgs built but does not import; see $CTRL_MSGS_BUILD/*.log"
  stamp_set control_msgs "$CTRL_MSGS_DIGEST"
else
  say "control_msgs up to date"
fi

# tf2_msgs' TFMessage, for /tf_static (src/tf2_msgs/README.md): not on PyPI, built the same way.
TF2_MSGS_BUILD="$ROOT/build/tf2_msgs"
TF2_MSGS_DIGEST="$(digest "$ROOT"/src/tf2_msgs/{CMakeLists.txt,package.xml} "$ROOT"/src/tf2_msgs/msg/*)-$REQ_DIGEST"
if ! stamp_ok tf2_msgs "$TF2_MSGS_DIGEST"; then
  command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 ||
    fail "no C compiler: tf2_msgs builds C type support. Install one (Debian: apt-get install build-essential)"
  command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 ||
    fail "no C++ compiler: install one (Debian: apt-get install build-essential)"
  "$VENV/bin/python" "$ROOT/scripts/fix_wheel_cmake_paths.py"
  say "building tf2_msgs into the venv"
  rm -rf "$TF2_MSGS_BUILD"; mkdir -p "$TF2_MSGS_BUILD"
  export AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
  if ! ( cd "$TF2_MSGS_BUILD" &&
         cmake "$ROOT/src/tf2_msgs" -DCMAKE_INSTALL_PREFIX="$VENV" -DBUILD_TESTING=OFF \
               -DPython3_EXECUTABLE="$VENV/bin/python" > "$TF2_MSGS_BUILD/configure.log" 2>&1 &&
         cmake --build . -j "$(nproc)" > "$TF2_MSGS_BUILD/build.log" 2>&1 &&
         cmake --install . > "$TF2_MSGS_BUILD/install.log" 2>&1 ); then
    tail -n 30 "$TF2_MSGS_BUILD"/*.log >&2
    fail "building tf2_msgs failed; the logs are in $TF2_MSGS_BUILD"
  fi
  "$VENV/bin/python" -c 'from tf2_msgs.msg import TFMessage' ||
    fail "tf2_msgs built but does not import; see $TF2_MSGS_BUILD/*.log"
  stamp_set tf2_msgs "$TF2_MSGS_DIGEST"
else
  say "tf2_msgs up to date"
fi

PKG_DIGEST="$(digest "$ROOT"/src/*/setup.py "$ROOT"/src/*/setup.cfg "$ROOT"/src/*/package.xml "$ROOT"/src/*/csrc/*.c)"
# The compiled heightmap kernel lives in the source tree (editable install): rebuild if it is gone.
if ! stamp_ok packages "$PKG_DIGEST" ||
   ! "$VENV/bin/python" -c 'import vpg_perception._heightmap_kernel' 2>/dev/null; then
  say "installing our Python packages (editable)"
  args=()
  for pkg in "${PY_PACKAGES[@]}"; do args+=(-e "$ROOT/src/$pkg"); done
  # setuptools' editable backend warns at length about same-named folders; keep real errors only.
  if ! "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
         "${args[@]}" > "$STAMPS/packages.log" 2>&1; then
    cat "$STAMPS/packages.log" >&2
    fail "pip could not install the packages under src/"
  fi
  "$VENV/bin/python" -c 'import vpg_perception._heightmap_kernel' ||
    fail "vpg_perception's heightmap kernel did not build; see $STAMPS/packages.log"
  stamp_set packages "$PKG_DIGEST"
else
  say "packages up to date"
fi
mkdir -p "$ROOT/bags"
say "ready: $VENV (activate with: source .venv/bin/activate)"
