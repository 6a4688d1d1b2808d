//! Shared by the heap tests over DDS (`dds_retention.rs`, `dds_write_heap.rs`): a
//! LOCALHOST participant on the test's own domain, a node, a `/diagnostics` message of a
//! chosen size, and the process's heap in use.

use msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue, Time};
use ros_conventions::memory::MemoryUse;
use ros_node::discovery::{DiscoveryConfig, DiscoveryRange, build_context};
use ros2_client::{Context, NodeName, NodeOptions};

/// A participant on `domain`, discovery on 127.0.0.1 only.
pub fn context(domain: u16) -> Context {
    build_context(&DiscoveryConfig {
        domain_id: domain,
        range: DiscoveryRange::Localhost,
        static_peers: vec![],
    })
    .expect("LOCALHOST context")
}

pub fn node(ctx: &Context, name: &str) -> ros2_client::Node {
    ctx.new_node(NodeName::new("/", name).unwrap(), NodeOptions::new())
        .unwrap()
}

/// A `/diagnostics` message with one status named `name` and these key/value pairs.
pub fn diagnostics(name: &str, values: Vec<KeyValue>) -> DiagnosticArray {
    let mut status = DiagnosticStatus::new(DiagnosticStatus::OK, name, "ok");
    status.values = values;
    DiagnosticArray {
        header: Header::new(Time { sec: 0, nanosec: 0 }, ""),
        status: vec![status],
    }
}

/// Bytes allocated and not freed, all arenas (glibc `mallinfo2`).
pub fn heap_in_use() -> i64 {
    MemoryUse::now()
        .heap_in_use_bytes
        .expect("glibc mallinfo2 (this test needs it)") as i64
}
