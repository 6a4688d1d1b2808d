#!/usr/bin/env bash
# The project's test command (README "Tests"), in two tiers:
#   fast  toolchain, the vendored RustDDS check, fmt, clippy, rustdoc, the pure crates'
#         dependency rules and tests: no DDS, no Python; fails early (a few minutes warm).
#   full  the Python venv (ros-rclpy wheels, rosbags), release node binaries, every Rust
#         test inside a loopback-only network namespace, RustDDS's own tests, rclpy tests.
# It installs what it needs on a fresh machine (cargo fetches the crates, pip the wheels),
# stops at the first failure, and prints each stage's duration at the end, failed or not.
#   ci/test.sh          # both tiers
#   ci/test.sh fast     # the fast tier only
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
tiers=${1:-all}
[[ "$tiers" == all || "$tiers" == fast ]] || { echo "usage: ci/test.sh [fast]" >&2; exit 2; }

stage_names=()
stage_secs=()
stage_start=$SECONDS
run_start=$SECONDS
finish_stage() {
    if ((${#stage_names[@]} > ${#stage_secs[@]})); then
        stage_secs+=($((SECONDS - stage_start)))
    fi
}
step() {
    finish_stage
    stage_names+=("$*")
    stage_start=$SECONDS
    printf '\n=== %s\n' "$*"
}
summary() {
    local rc=$?
    finish_stage
    printf '\n=== stage durations (%s)\n' "$([[ $rc == 0 ]] && echo "all passed" || echo "FAILED in the last stage")"
    for i in "${!stage_names[@]}"; do
        printf '%6ss  %s\n' "${stage_secs[$i]}" "${stage_names[$i]}"
    done
    printf '%6ss  total\n' "$((SECONDS - run_start))"
}
trap summary EXIT

step "[fast] toolchain (rust-toolchain.toml)"
ci/toolchain.sh

step "[fast] vendor/rustdds is RustDDS 0.15.1 + vendor/patches, every patched site marked"
vendor/check.sh
vendor/check-selftest.sh # and it fails, and says why, when vendor/ is altered

step "[fast] cargo fmt --check"
cargo fmt --all -- --check

step "[fast] cargo clippy (all targets, all features, warnings are errors)"
cargo clippy --workspace --all-targets --all-features -- -D warnings

step "[fast] cargo doc (warnings are errors: broken intra-doc links among them)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --all-features

step "[fast] the pure crates have no middleware, and the controller does not know the plant"
for crate in plant_sim farc_controller ros_conventions; do
    deps=$(cargo tree -p "$crate" -e normal --prefix none --no-default-features)
    if grep -Eq '^(ros2-client|rustdds|tokio|futures|mio) ' <<<"$deps"; then
        echo "FAIL: $crate depends on middleware:" >&2
        grep -E '^(ros2-client|rustdds|tokio|futures|mio) ' <<<"$deps" >&2
        exit 1
    fi
done
# Their tests, too, build without any of the tools' or the nodes' heavy dependencies.
heavy='^(rusqlite|libsqlite3-sys|plotters|image|clap|ros2-client|rustdds|tokio|mio|closed_loop|farc_tools) '
deps=$(cargo tree -p plant_sim -p farc_controller -p ros_conventions -e normal,dev --prefix none --no-default-features)
if grep -Eq "$heavy" <<<"$deps"; then
    echo "FAIL: the pure crates' tests depend on:" >&2
    grep -E "$heavy" <<<"$deps" | sort -u >&2
    exit 1
fi
if cargo tree -p farc_controller -e normal --prefix none | grep -q '^plant_sim v'; then
    echo "FAIL: farc_controller depends on plant_sim (the law must be model-free)" >&2
    exit 1
fi

step "[fast] the pure crates' tests (plant_sim, farc_controller without their nodes, ros_conventions)"
cargo test -p plant_sim -p farc_controller -p ros_conventions --no-default-features

[[ "$tiers" == fast ]] && exit 0

step "[full] Python venv: ros-rclpy (Kilted, Fast DDS), message wheels, rosbags, pytest"
launch_scripts/setup_python.sh

step "[full] node binaries and bag tools (release, used by the DDS and bag tests)"
cargo build --release -p plant_sim --bin plant_sim -p farc_controller --bin farc_controller \
    -p farc_tools --bin farc_offline --bin farc_bag

step "[full] Rust tests (workspace, all features), run inside a loopback-only network namespace"
# Build first (cargo may need the registry), then run offline inside the namespace: some
# tests create DDS participants, whose traffic must never reach a real interface.
cargo test --workspace --all-features --exclude system_tests --no-run
cargo test --release -p system_tests --no-run
tests/netns.sh cargo test --offline --workspace --all-features --exclude system_tests
tests/netns.sh cargo test --offline --release -p system_tests

step "[full] RustDDS as we patched it (vendor/rustdds, see vendor/README.md): its own unit tests"
# Built with our Cargo.lock and our build's features (vendor/test.sh says how); some of
# the tests open sockets, so they run inside the namespace.
vendor/test.sh build
tests/netns.sh vendor/test.sh run

step "[full] Python tests (rclpy as a real ROS 2 client)"
# shellcheck source=../launch_scripts/python_env.sh
source launch_scripts/python_env.sh
tests/netns.sh python -m pytest tests/python -q
