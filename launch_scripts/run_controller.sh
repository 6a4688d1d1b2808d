#!/usr/bin/env bash
# Start the farc_controller node with launch_scripts/params/farc_controller.yaml (extra
# arguments are passed on, e.g. `-p controller:=pd`). Builds it first if needed.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here/.."
cargo build --release -q -p farc_controller --bin farc_controller
exec target/release/farc_controller --ros-args --params-file "$here/params/farc_controller.yaml" "$@"
