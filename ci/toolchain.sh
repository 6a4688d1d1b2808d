#!/usr/bin/env bash
# Makes the toolchain pinned in rust-toolchain.toml available without a download: if rustup
# does not have it but its `stable` toolchain is that version, links `stable` under the
# pinned name (as `<version>-<host>` in rustup's toolchains directory). Fails with a clear
# message otherwise. Prints the toolchain in use.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
pinned=$(sed -n 's/^channel = "\(.*\)"$/\1/p' rust-toolchain.toml)
[[ -n "$pinned" ]] || { echo "ci/toolchain.sh: no channel in rust-toolchain.toml" >&2; exit 1; }
if command -v rustup >/dev/null; then
    home=${RUSTUP_HOME:-$HOME/.rustup}
    host=$(rustc +stable -vV 2>/dev/null | sed -n "s/^host: //p" || true)
    if [[ ! -e "$home/toolchains/$pinned-$host" ]]; then
        stable=$(rustc +stable --version 2>/dev/null | awk '{print $2}' || true)
        if [[ "$stable" == "$pinned" ]]; then
            ln -s "$home/toolchains/stable-$host" "$home/toolchains/$pinned-$host"
            echo "ci/toolchain.sh: linked stable ($stable) as $pinned-$host"
        else
            echo "ci/toolchain.sh: rust-toolchain.toml pins $pinned; rustup has no such toolchain" \
                "and stable is ${stable:-missing}: install it with 'rustup toolchain install $pinned'" >&2
            exit 1
        fi
    fi
fi
rustc --version
