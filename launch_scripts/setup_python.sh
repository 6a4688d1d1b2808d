#!/usr/bin/env bash
# Creates (or brings up to date) the Python environment of the FARC tests:
# a CPython 3.11 venv holding rclpy (ROS 2 Kilted wheels from PyPI),
# rmw_fastrtps_cpp, the message packages, rosbags and pytest, pinned in
# tests/python/requirements.txt.
#
#   launch_scripts/setup_python.sh            # venv at ${FARC_VENV:-<repo>/.venv}
#   source launch_scripts/python_env.sh       # then use it
#   python -m pytest tests/python -q
#
# Idempotent: when the venv already holds exactly the pinned requirements
# (a stamp file keyed on requirements.txt and the interpreter) and rclpy
# imports, it does nothing. FARC_VENV_FORCE=1 reinstalls anyway.
#
# Environment:
#   FARC_VENV         where the venv lives (default <repo>/.venv)
#   FARC_PYTHON       interpreter to build it from (must be CPython 3.11;
#                     default: python3.11, else python3 if it is 3.11)
#   FARC_VENV_FORCE   1 = reinstall even if the stamp matches
#   FARC_NO_APT       1 = never apt-get install a missing python3.11/venv
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv_from_env="${FARC_VENV:-}"
venv="${venv_from_env:-$repo/.venv}"
export FARC_VENV="$venv" # for python_env.sh below
requirements="$repo/tests/python/requirements.txt"
stamp="$venv/.farc-requirements.sha256"

log() { printf 'setup_python: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

[[ -f "$requirements" ]] || die "missing $requirements"

is_py311() { # is "$1" a working CPython 3.11?
    "$1" -c 'import sys, platform; sys.exit(0 if sys.version_info[:2] == (3, 11) and platform.python_implementation() == "CPython" else 1)' \
        >/dev/null 2>&1
}

find_python() {
    local c
    for c in "${FARC_PYTHON:-}" python3.11 python3 /usr/bin/python3.11 /usr/local/bin/python3.11; do
        [[ -n "$c" ]] || continue
        if command -v "$c" >/dev/null 2>&1 && is_py311 "$c"; then
            # The real interpreter, not a pyenv shim or a symlink chain.
            "$c" -c 'import sys; print(sys.executable)'
            return 0
        fi
    done
    return 1
}

apt_allowed() { [[ "${FARC_NO_APT:-0}" != 1 && "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; }

apt_install() {
    log "apt-get install $*"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

if [[ -n "${FARC_PYTHON:-}" ]] && ! is_py311 "$FARC_PYTHON"; then
    die "FARC_PYTHON=$FARC_PYTHON is not CPython 3.11 (the ros-* wheels are cp311 only)"
fi
if ! python="$(find_python)"; then
    if apt_allowed; then
        apt_install python3.11 python3.11-venv
        python="$(find_python)" || die "no CPython 3.11 even after apt-get install python3.11"
    else
        die "no CPython 3.11 found (tried \$FARC_PYTHON, python3.11, python3); the ros-* wheels need exactly 3.11"
    fi
fi

# Debian splits venv/ensurepip into python3.11-venv.
if ! "$python" -c 'import venv, ensurepip' >/dev/null 2>&1; then
    if apt_allowed; then
        apt_install python3.11-venv
    else
        die "$python lacks the venv/ensurepip modules: apt-get install python3.11-venv"
    fi
fi

py_id="$("$python" -c 'import sys; print(sys.implementation.cache_tag, sys.version.split()[0], sys.platform)')"
want_stamp="$({ cat "$requirements"; echo "$py_id"; } | sha256sum | cut -d' ' -f1)"

venv_ok() { [[ -x "$venv/bin/python" ]] && is_py311 "$venv/bin/python"; }

if venv_ok && [[ "${FARC_VENV_FORCE:-0}" != 1 && -f "$stamp" && "$(cat "$stamp")" == "$want_stamp" ]]; then
    # shellcheck source=SCRIPTDIR/python_env.sh
    if (source "$repo/launch_scripts/python_env.sh" && python -c 'import rclpy, rosbags, pytest') >/dev/null 2>&1; then
        log "up to date: $venv ($py_id)"
        exit 0
    fi
    log "stamp matches but rclpy does not import: reinstalling"
fi

if [[ -e "$venv" ]] && ! venv_ok; then
    log "removing broken or non-3.11 venv at $venv"
    rm -rf "$venv"
fi
if [[ ! -e "$venv" ]]; then
    log "creating venv at $venv with $python ($py_id)"
    "$python" -m venv "$venv"
fi

rm -f "$stamp"
start=$SECONDS
log "installing $requirements"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-input \
    --require-virtualenv -r "$requirements"

# Prove the install works: import rclpy with the environment other scripts
# will use, and make a node: a DDS participant, so inside a loopback-only namespace
# (launch_scripts/isolate.sh; it warns if it cannot make one).
# shellcheck source=SCRIPTDIR/python_env.sh
(
    source "$repo/launch_scripts/python_env.sh"
    # shellcheck source=SCRIPTDIR/isolate.sh
    source "$repo/launch_scripts/isolate.sh"
    farc_isolated python - <<'EOF'
import rclpy
from rclpy.context import Context
ctx = Context()
rclpy.init(context=ctx)
node = rclpy.create_node("farc_setup_check", context=ctx)
node.destroy_node()
rclpy.shutdown(context=ctx)
EOF
) || die "the venv was installed but rclpy does not work; see the errors above"

echo "$want_stamp" >"$stamp"
log "done in $((SECONDS - start)) s: $venv"
if [[ -n "$venv_from_env" ]]; then
    log "use it with: export FARC_VENV=$venv; source $repo/launch_scripts/python_env.sh"
else
    log "use it with: source $repo/launch_scripts/python_env.sh"
fi
