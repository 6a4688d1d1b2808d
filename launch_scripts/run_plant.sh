#!/usr/bin/env bash
# Start the plant_sim node with launch_scripts/params/plant_sim.yaml (extra arguments are
# passed on, e.g. `-- --ros-args -p gravity_mode:=space`). Builds it first if needed.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here/.."
cargo build --release -q -p plant_sim --bin plant_sim
exec target/release/plant_sim --ros-args --params-file "$here/params/plant_sim.yaml" "$@"
