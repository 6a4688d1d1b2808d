//! The DDS side of discovery: a ros2-client `Context` built from the settings that
//! `ros_conventions::discovery` resolves from the ROS 2 environment (re-exported here, so
//! that this module stays the one place a node needs: [`DiscoveryConfig::from_env`],
//! [`DiscoveryConfig::from_process_env`], then [`build_context`]).
//!
//! # What [`build_context`] makes of each range (RustDDS 0.15)
//!
//! - `SUBNET`, `SYSTEM_DEFAULT`: RustDDS's defaults: every IPv4 interface is advertised,
//!   SPDP goes to the multicast group 239.255.0.1 on every multicast-capable interface and,
//!   by unicast, to the well-known discovery ports of participants 0–11 on 127.0.0.1.
//! - `LOCALHOST`: `DomainParticipantBuilder::with_only_networks([127.0.0.1])`: only
//!   127.0.0.1 is advertised (SPDP locators, proven by a test that decodes the participant's
//!   SPDP datagram), multicast is joined and sent only on the loopback interface (not at all
//!   where `lo` has no `MULTICAST` flag, the Linux default), and same-host discovery uses the
//!   unicast localhost announcements. Not a firewall: the unicast sockets still bind
//!   `0.0.0.0`, so a datagram sent to this host's LAN address at the participant's port is
//!   still received; and a remote peer that learned our port could still get answers.
//!   Limitation (RustDDS 0.15, measured by a test): a participant whose only locators are
//!   unicast loopback ones does not deliver between its own endpoints, so where `lo` cannot
//!   multicast (the Linux default) **two nodes sharing one LOCALHOST `Context` do not hear
//!   each other**, nor does a node hear its own publications; give each node its own
//!   `Context` (two LOCALHOST contexts of one process talk within ~0.1 s). With multicast
//!   enabled on `lo` (`ip link set lo multicast on` and a 224.0.0.0/4 route, as
//!   `tests/netns.sh` does) the participant also advertises 239.255.0.1 and nodes of one
//!   `Context` do hear each other. The same limitation hits `SUBNET` on a host whose only IPv4
//!   address is 127.0.0.1 without loopback multicast; with a non-loopback address, `SUBNET`
//!   nodes of one `Context` hear each other (measured by hand in a network namespace).
//! - `OFF`: `with_only_networks([])` and `same_host_loopback(false)`: the participant
//!   advertises no locator at all, joins and sends no multicast, and announces itself to no
//!   one. What RustDDS does not allow is closing its sockets: they still listen on `0.0.0.0`
//!   at the well-known ports, so a participant that announces itself to those ports (RustDDS
//!   does, to 127.0.0.1; Fast DDS with `LOCALHOST`) is still heard; a peer on another host that
//!   sends to this host's address could be too. Measured (test
//!   `off_announces_nothing_and_exchanges_no_data_with_a_localhost_node`, 11 s, longer than
//!   RustDDS's 10 s SPDP period): the `OFF` participant sent no SPDP announcement to the
//!   localhost discovery ports, a `LOCALHOST` participant of the same domain on the same host
//!   did not discover it, and no user data flowed in either direction, with and without
//!   multicast on `lo`. With multicast on, this needs the vendored RustDDS's
//!   `IP_MULTICAST_ALL = 0` on its sockets (`vendor/README.md`): by Linux's default the
//!   `OFF` participant's sockets at the well-known ports received the groups its
//!   neighbours joined. An `OFF` node does not even receive its own publications (no
//!   locators at all, see the `LOCALHOST` limitation), whereas rmw's `OFF` still lets the
//!   nodes of one process communicate: an `OFF` node is isolated, full stop. Not checked:
//!   Fast DDS or Cyclone DDS peers against an `OFF` participant.
//! - `ROS_STATIC_PEERS`: RustDDS has no initial-peers setting, so the peers are kept in the
//!   configuration for information and [`build_context`] logs a warning that they are not
//!   used. A remote peer can still reach a `SUBNET` participant by multicast, or by listing
//!   this host in its own static peers.

use std::net::{IpAddr, Ipv4Addr};

use ros2_client::Context;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use thiserror::Error;

pub use ros_conventions::discovery::{
    DiscoveryConfig, DiscoveryError, DiscoveryRange, DiscoveryWarning, ENV_DISCOVERY_RANGE,
    ENV_DOMAIN_ID, ENV_LOCALHOST_ONLY, ENV_STATIC_PEERS, LOG_TARGET, MAX_DOMAIN_ID,
    MAX_STATIC_PEER_LEN,
};

/// Failure of [`build_context`].
#[derive(Debug, Error)]
pub enum ContextError {
    /// The configuration's domain id is larger than [`MAX_DOMAIN_ID`] (possible only for a
    /// `DiscoveryConfig` built by hand).
    #[error("domain id {domain_id} is out of range 0..=232")]
    DomainIdOutOfRange {
        /// The domain id.
        domain_id: u16,
    },
    /// RustDDS could not create the participant, or ros2-client its context.
    #[error(
        "cannot create the DDS participant (domain {domain_id}, discovery range {range}): {source}"
    )]
    Create {
        /// The domain id.
        domain_id: u16,
        /// The discovery range.
        range: DiscoveryRange,
        /// The middleware's error.
        #[source]
        source: ros2_client::CreateError,
    },
}

/// The RustDDS participant builder for `cfg` (domain and network settings, see the module
/// docs), for callers that want to add settings of their own before
/// `Context::from_domain_participant(builder.build()?)`.
pub fn participant_builder(cfg: &DiscoveryConfig) -> DomainParticipantBuilder {
    let builder = DomainParticipantBuilder::new(cfg.domain_id);
    match cfg.range {
        DiscoveryRange::Subnet | DiscoveryRange::SystemDefault => builder,
        DiscoveryRange::Localhost => builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]),
        DiscoveryRange::Off => builder
            .with_only_networks(Vec::<IpAddr>::new())
            .same_host_loopback(false),
    }
}

/// Create the DDS participant for `cfg` and a ros2-client `Context` on it. Logs a warning if
/// `cfg.static_peers` is not empty (RustDDS cannot use them). What each range achieves is in
/// the module docs.
pub fn build_context(cfg: &DiscoveryConfig) -> Result<Context, ContextError> {
    if cfg.domain_id > MAX_DOMAIN_ID {
        return Err(ContextError::DomainIdOutOfRange {
            domain_id: cfg.domain_id,
        });
    }
    if !cfg.static_peers.is_empty() {
        log::warn!(
            "ROS_STATIC_PEERS {:?} not used: RustDDS has no initial-peers setting",
            cfg.static_peers
        );
    }
    let create = |source: ros2_client::CreateError| ContextError::Create {
        domain_id: cfg.domain_id,
        range: cfg.range,
        source,
    };
    let participant = participant_builder(cfg)
        .build()
        .map_err(|e| create(e.into()))?;
    Context::from_domain_participant(participant).map_err(create)
}
