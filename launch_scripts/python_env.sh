# shellcheck shell=bash
# Source me (bash): the environment the rclpy wheels in the FARC venv need.
#
#   source launch_scripts/python_env.sh     # after launch_scripts/setup_python.sh
#
# What the PyPI ros-* wheels need, found by trying:
# * LD_LIBRARY_PATH = <venv>/lib (librcl, librmw_fastrtps_cpp, libfastdds,
#   the message typesupport libraries) + every
#   <site-packages>/ros_*.libs (their vendored libssl, tinyxml2, lttng, …).
#   Without it `import rclpy` fails: "librcl_action.so: cannot open shared
#   object file".
# * The wheels' own fix (ros-wheels-bootstrapper, a .pth file) re-executes
#   every Python start with that LD_LIBRARY_PATH unless
#   _ROS_WHEELS_BOOTSTRAP_COMPLETE is set. We set both, so Python starts
#   once and the library path is deterministic.
# * AMENT_PREFIX_PATH = <venv>: the ament index (share/ament_index) lives
#   there; ament_index_python raises without it.
# * RMW_IMPLEMENTATION = rmw_fastrtps_cpp: the only RMW installed (it is the
#   default, but say so).
# * ROS_DISTRO = kilted: the wheels do not set it; ros2-client warns
#   "ROS_DISTRO is not set" and checks it against its distro feature.
# The variables are set relative to the venv, so a venv elsewhere
# (FARC_VENV) works the same. Nothing else of the caller's shell changes
# (no `set -e`, no exit).

_farc_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export FARC_VENV="${FARC_VENV:-$_farc_repo/.venv}"

if [[ ! -x "$FARC_VENV/bin/python" ]]; then
    echo "python_env.sh: no venv at $FARC_VENV; run $_farc_repo/launch_scripts/setup_python.sh first" >&2
    unset _farc_repo
    # shellcheck disable=SC2317  # exit only when run instead of sourced
    return 1 2>/dev/null || exit 1
fi

# Prepends $2 to the colon-separated variable named $1, dropping earlier copies.
_farc_prepend() {
    local var="$1" dir="$2" old out="" part
    old="${!var:-}"
    IFS=: read -r -a _farc_parts <<<"$old"
    for part in "${_farc_parts[@]}"; do
        [[ -n "$part" && "$part" != "$dir" ]] && out="${out:+$out:}$part"
    done
    unset _farc_parts
    export "$var=$dir${out:+:$out}"
}

_farc_site=""
for _farc_d in "$FARC_VENV"/lib/python3.*/site-packages; do
    [[ -d "$_farc_d" ]] && _farc_site="$_farc_d"
done

# Reverse-sorted prepends give a sorted, deterministic order with <venv>/lib first.
if [[ -n "$_farc_site" ]]; then
    while IFS= read -r _farc_d; do
        _farc_prepend LD_LIBRARY_PATH "$_farc_d"
    done < <(find "$_farc_site" -maxdepth 1 -type d -name 'ros_*.libs' | LC_ALL=C sort -r)
fi
_farc_prepend LD_LIBRARY_PATH "$FARC_VENV/lib"
_farc_prepend AMENT_PREFIX_PATH "$FARC_VENV"
_farc_prepend PATH "$FARC_VENV/bin"

export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export ROS_DISTRO=kilted
export ROS_VERSION=2
export ROS_PYTHON_VERSION=3
export VIRTUAL_ENV="$FARC_VENV"
export FARC_REPO="$_farc_repo"
export PYTHONNOUSERSITE=1

unset _farc_repo _farc_site _farc_d
unset -f _farc_prepend
