#!/usr/bin/env bash
# The project's test command (README "Tests"): installs what it needs on a fresh machine
# (the Python venv with the ros-rclpy wheels and rosbags; cargo fetches the crates), then
# runs every check. Exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

step() { printf '\n=== %s\n' "$*"; }

step "vendor/rustdds is RustDDS 0.15.1 + vendor/patches, every patched site marked"
vendor/check.sh
vendor/check-selftest.sh # and it fails, and says why, when vendor/ is altered

step "Python venv: ros-rclpy (Kilted, Fast DDS), message wheels, rosbags, pytest"
launch_scripts/setup_python.sh

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (all targets, all features, warnings are errors)"
cargo clippy --workspace --all-targets --all-features -- -D warnings

step "the pure crates have no middleware, and the controller does not know the plant"
for crate in plant_sim farc_controller; do
    deps=$(cargo tree -p "$crate" -e normal --prefix none --no-default-features)
    if grep -Eq '^(ros2-client|rustdds|tokio|mio) ' <<<"$deps"; then
        echo "FAIL: $crate depends on middleware:" >&2
        grep -E '^(ros2-client|rustdds|tokio|mio) ' <<<"$deps" >&2
        exit 1
    fi
done
if cargo tree -p farc_controller -e normal --prefix none | grep -q '^plant_sim v'; then
    echo "FAIL: farc_controller depends on plant_sim (the law must be model-free)" >&2
    exit 1
fi
cargo test -p plant_sim -p farc_controller --no-default-features

step "node binaries and bag tools (release, used by the DDS and bag tests)"
cargo build --release -p plant_sim --bin plant_sim -p farc_controller --bin farc_controller \
    -p closed_loop --bin farc_offline --bin farc_bag

step "Rust tests (workspace, all features), run inside a loopback-only network namespace"
# Build first (cargo may need the registry), then run offline inside the namespace: some
# tests create DDS participants, whose traffic must never reach a real interface.
cargo test --workspace --all-features --exclude system_tests --no-run
cargo test --release -p system_tests --no-run
tests/netns.sh cargo test --offline --workspace --all-features --exclude system_tests
tests/netns.sh cargo test --offline --release -p system_tests

step "RustDDS as we patched it (vendor/rustdds, see vendor/README.md): its own unit tests"
# Built with our Cargo.lock and our build's features (vendor/test.sh says how); some of
# the tests open sockets, so they run inside the namespace.
vendor/test.sh build
tests/netns.sh vendor/test.sh run

step "Python tests (rclpy as a real ROS 2 client)"
# shellcheck source=../launch_scripts/python_env.sh
source launch_scripts/python_env.sh
tests/netns.sh python -m pytest tests/python -q
