//! Tests of `ros_node::discovery`: the ROS environment (`ROS_DOMAIN_ID`,
//! `ROS_AUTOMATIC_DISCOVERY_RANGE`, `ROS_STATIC_PEERS`, `ROS_LOCALHOST_ONLY`) with rcl's
//! precedence, and what `build_context` makes of the ranges on the wire.
//!
//! The DDS tests stay on 127.0.0.1 and use domains 77–79 so as not to meet other tests
//! (which use the default domain 0). The LOCALHOST proof decodes the participant's own SPDP
//! announcement (RTPS 2.x, sections 8.5.3 and 9.6: DATA submessage from
//! `ENTITYID_SPDP_BUILTIN_PARTICIPANT_WRITER`, parameter list with `PID_*_LOCATOR`) as received
//! on a plain UDP socket bound to a well-known localhost discovery port, so it checks what peers
//! actually learn, not RustDDS's view of itself. It is meaningful on a host that also has a
//! non-loopback IPv4 interface (the development and CI machines do), which SUBNET would
//! advertise.

use std::collections::HashMap;
use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use ros_node::discovery::{
    ContextError, DiscoveryConfig, DiscoveryError, DiscoveryRange, DiscoveryWarning, LOG_TARGET,
    build_context,
};
use ros2_client::dds::rustdds::{DomainParticipantStatusEvent, RTPSEntity, StatusEvented};
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions, QosProfile};

// ----- environment helpers --------------------------------------------------------------------

fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
    let map: HashMap<String, String> = vars
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    move |k| map.get(k).cloned()
}

fn resolve(
    vars: &[(&str, &str)],
) -> Result<(DiscoveryConfig, Vec<DiscoveryWarning>), DiscoveryError> {
    DiscoveryConfig::from_env_with_warnings(env(vars))
}

fn cfg(vars: &[(&str, &str)]) -> DiscoveryConfig {
    resolve(vars).unwrap().0
}

/// Collects the warnings logged by the discovery rules (target [`LOG_TARGET`], in
/// `ros_conventions`) and by the context builder (`ros_node::discovery`).
struct Capture;
static LOGS: Mutex<Vec<String>> = Mutex::new(Vec::new());
impl log::Log for Capture {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        m.level() <= log::Level::Warn
    }
    fn log(&self, r: &log::Record<'_>) {
        if r.target() == LOG_TARGET || r.target() == "ros_node::discovery" {
            LOGS.lock().unwrap().push(r.args().to_string());
        }
    }
    fn flush(&self) {}
}
static CAPTURE: Capture = Capture;

fn logged_containing(needle: &str) -> bool {
    if log::set_logger(&CAPTURE).is_ok() {
        log::set_max_level(log::LevelFilter::Warn);
    }
    LOGS.lock().unwrap().iter().any(|m| m.contains(needle))
}

fn install_logger() {
    let _ = logged_containing("");
}

// ----- pure: the environment ------------------------------------------------------------------

#[test]
fn nothing_set_gives_domain_0_subnet_no_peers() {
    let (c, w) = resolve(&[]).unwrap();
    assert_eq!(
        c,
        DiscoveryConfig {
            domain_id: 0,
            range: DiscoveryRange::Subnet,
            static_peers: vec![]
        }
    );
    assert!(w.is_empty());
}

#[test]
fn empty_values_count_as_unset() {
    let (c, w) = resolve(&[
        ("ROS_DOMAIN_ID", ""),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", ""),
        ("ROS_STATIC_PEERS", ""),
        ("ROS_LOCALHOST_ONLY", ""),
    ])
    .unwrap();
    assert_eq!(c, DiscoveryConfig::default());
    assert!(w.is_empty());
}

#[test]
fn valid_domain_ids() {
    for (v, d) in [("0", 0), ("42", 42), (" 7 ", 7), ("232", 232), ("007", 7)] {
        assert_eq!(cfg(&[("ROS_DOMAIN_ID", v)]).domain_id, d, "{v:?}");
    }
}

#[test]
fn invalid_domain_ids_name_the_value() {
    for v in ["abc", "0x10", "12abc", "-1", "1.5", "+3", " "] {
        match resolve(&[("ROS_DOMAIN_ID", v)]) {
            Err(e @ DiscoveryError::DomainIdNotANumber { .. }) => {
                assert_eq!(e, DiscoveryError::DomainIdNotANumber { value: v.into() });
                assert!(e.to_string().contains(&format!("`{v}`")), "{e}");
            }
            other => panic!("{v:?}: {other:?}"),
        }
    }
    for v in ["233", "250", "65536", "99999999999999999999999"] {
        match resolve(&[("ROS_DOMAIN_ID", v)]) {
            Err(e @ DiscoveryError::DomainIdOutOfRange { .. }) => {
                assert_eq!(e, DiscoveryError::DomainIdOutOfRange { value: v.into() });
                assert!(
                    e.to_string().contains(v) && e.to_string().contains("0..=232"),
                    "{e}"
                );
            }
            other => panic!("{v:?}: {other:?}"),
        }
    }
}

#[test]
fn every_range_and_invalid_ones() {
    for (v, r) in [
        ("SUBNET", DiscoveryRange::Subnet),
        ("LOCALHOST", DiscoveryRange::Localhost),
        ("OFF", DiscoveryRange::Off),
        ("SYSTEM_DEFAULT", DiscoveryRange::SystemDefault),
    ] {
        assert_eq!(cfg(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", v)]).range, r);
        assert_eq!(r.as_env_str(), v);
        assert_eq!(DiscoveryRange::from_env_str(v), Ok(r));
    }
    for v in ["localhost", "SUBNETS", "ON", "1"] {
        let e = resolve(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", v)]).unwrap_err();
        assert_eq!(e, DiscoveryError::InvalidRange { value: v.into() });
        assert!(e.to_string().contains(&format!("`{v}`")), "{e}");
    }
}

#[test]
fn static_peers_are_split_on_semicolons() {
    let c = cfg(&[("ROS_STATIC_PEERS", "192.168.0.1;remote.com;;host-3;")]);
    assert_eq!(c.static_peers, ["192.168.0.1", "remote.com", "host-3"]);
    assert_eq!(c.range, DiscoveryRange::Subnet);
    let c = cfg(&[
        ("ROS_STATIC_PEERS", "a"),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
    ]);
    assert_eq!(c.static_peers, ["a"]);
}

#[test]
fn too_long_static_peer_is_skipped_with_a_warning() {
    let long = "h".repeat(256);
    let ok255 = "k".repeat(255);
    let peers = format!("a;{long};{ok255}");
    let (c, w) = resolve(&[("ROS_STATIC_PEERS", &peers)]).unwrap();
    assert_eq!(c.static_peers, ["a".to_string(), ok255]);
    assert_eq!(w, [DiscoveryWarning::StaticPeerTooLong { peer: long }]);
}

#[test]
fn localhost_only_alone_means_localhost_and_a_deprecation_warning() {
    let (c, w) = resolve(&[("ROS_LOCALHOST_ONLY", "1")]).unwrap();
    assert_eq!(c.range, DiscoveryRange::Localhost);
    assert_eq!(
        w,
        [DiscoveryWarning::LocalhostOnlyDeprecated { value: "1".into() }]
    );
}

#[test]
fn localhost_only_overrides_range_and_drops_peers_with_a_warning() {
    let (c, w) = resolve(&[
        ("ROS_LOCALHOST_ONLY", "1"),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
        ("ROS_STATIC_PEERS", "peer1;peer2"),
        ("ROS_DOMAIN_ID", "5"),
    ])
    .unwrap();
    assert_eq!(
        c,
        DiscoveryConfig {
            domain_id: 5,
            range: DiscoveryRange::Localhost,
            static_peers: vec![]
        }
    );
    assert_eq!(
        w,
        [
            DiscoveryWarning::LocalhostOnlyDeprecated { value: "1".into() },
            DiscoveryWarning::LocalhostOnlyOverrides {
                range: Some(DiscoveryRange::Subnet),
                dropped_peers: vec!["peer1".into(), "peer2".into()],
            },
        ]
    );
    let text = w[1].to_string();
    assert!(text.contains("SUBNET") && text.contains("peer1"), "{text}");

    // OFF is overridden too (rcl: localhost_only prevails).
    let (c, w) = resolve(&[
        ("ROS_LOCALHOST_ONLY", "1"),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF"),
    ])
    .unwrap();
    assert_eq!(c.range, DiscoveryRange::Localhost);
    assert!(w.contains(&DiscoveryWarning::LocalhostOnlyOverrides {
        range: Some(DiscoveryRange::Off),
        dropped_peers: vec![]
    }));
}

#[test]
fn localhost_only_with_localhost_range_is_no_conflict() {
    let (c, w) = resolve(&[
        ("ROS_LOCALHOST_ONLY", "1"),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
    ])
    .unwrap();
    assert_eq!(c.range, DiscoveryRange::Localhost);
    assert_eq!(
        w,
        [DiscoveryWarning::LocalhostOnlyDeprecated { value: "1".into() }]
    );
}

#[test]
fn localhost_only_other_values_disable_it() {
    let (c, w) = resolve(&[("ROS_LOCALHOST_ONLY", "0")]).unwrap();
    assert_eq!(c.range, DiscoveryRange::Subnet);
    assert_eq!(
        w,
        [DiscoveryWarning::LocalhostOnlyDeprecated { value: "0".into() }]
    );
    let c = cfg(&[
        ("ROS_LOCALHOST_ONLY", "true"),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF"),
    ]);
    assert_eq!(
        c.range,
        DiscoveryRange::Off,
        "only `1` enables ROS_LOCALHOST_ONLY"
    );
}

#[test]
fn invalid_range_is_an_error_even_when_localhost_only_overrides_it() {
    assert_eq!(
        resolve(&[
            ("ROS_LOCALHOST_ONLY", "1"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCAL")
        ])
        .unwrap_err(),
        DiscoveryError::InvalidRange {
            value: "LOCAL".into()
        }
    );
}

#[test]
fn off_ignores_static_peers_with_a_warning() {
    let (c, w) = resolve(&[
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF"),
        ("ROS_STATIC_PEERS", "p1"),
    ])
    .unwrap();
    assert_eq!(c.range, DiscoveryRange::Off);
    assert!(c.static_peers.is_empty());
    assert_eq!(
        w,
        [DiscoveryWarning::StaticPeersIgnoredWhenOff {
            peers: vec!["p1".into()]
        }]
    );
}

#[test]
fn from_env_logs_the_warnings() {
    install_logger();
    let c = DiscoveryConfig::from_env(env(&[
        ("ROS_LOCALHOST_ONLY", "1"),
        ("ROS_STATIC_PEERS", "peer-logged-by-from-env"),
    ]))
    .unwrap();
    assert_eq!(c.range, DiscoveryRange::Localhost);
    assert!(logged_containing("peer-logged-by-from-env"));
    assert!(logged_containing("ROS_LOCALHOST_ONLY=1 is deprecated"));
}

// ----- DDS: build_context ---------------------------------------------------------------------

/// RTPS 2.x 9.6.1.3 default port mapping, with RustDDS's PB=7400, DG=250, PG=2, d1=10.
fn spdp_unicast_port(domain: u16, participant_id: u16) -> u16 {
    7400 + 250 * domain + 10 + 2 * participant_id
}

/// The last of the 12 participant slots RustDDS announces to on 127.0.0.1; a participant
/// built after this socket is bound takes a lower slot.
fn bind_spdp_probe(domain: u16) -> UdpSocket {
    let sock = UdpSocket::bind(SocketAddrV4::new(
        Ipv4Addr::LOCALHOST,
        spdp_unicast_port(domain, 11),
    ))
    .expect("bind the localhost SPDP probe port");
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    sock
}

#[derive(Debug, Default)]
struct SpdpLocators {
    metatraffic_unicast: Vec<SocketAddrV4>,
    metatraffic_multicast: Vec<SocketAddrV4>,
    default_unicast: Vec<SocketAddrV4>,
    default_multicast: Vec<SocketAddrV4>,
    /// Locators of a kind other than UDPv4 (kind, 16-byte address).
    other: Vec<(i32, [u8; 16])>,
}

impl SpdpLocators {
    fn all(&self) -> impl Iterator<Item = &SocketAddrV4> {
        self.metatraffic_unicast
            .iter()
            .chain(&self.metatraffic_multicast)
            .chain(&self.default_unicast)
            .chain(&self.default_multicast)
    }
}

fn u16_at(b: &[u8], at: usize, le: bool) -> Option<u16> {
    let x: [u8; 2] = b.get(at..at + 2)?.try_into().ok()?;
    Some(if le {
        u16::from_le_bytes(x)
    } else {
        u16::from_be_bytes(x)
    })
}

fn u32_at(b: &[u8], at: usize, le: bool) -> Option<u32> {
    let x: [u8; 4] = b.get(at..at + 4)?.try_into().ok()?;
    Some(if le {
        u32::from_le_bytes(x)
    } else {
        u32::from_be_bytes(x)
    })
}

/// Walk a parameter list from `at`; returns (pid, value) pairs and the offset after the
/// sentinel.
/// (parameter id, value) pairs of an RTPS parameter list.
type Parameters<'a> = Vec<(u16, &'a [u8])>;

fn parameter_list(b: &[u8], mut at: usize, le: bool) -> Option<(Parameters<'_>, usize)> {
    let mut out = Vec::new();
    loop {
        let pid = u16_at(b, at, le)?;
        let len = u16_at(b, at + 2, le)? as usize;
        at += 4;
        if pid == 0x0001 {
            return Some((out, at + len));
        }
        out.push((pid, b.get(at..at + len)?));
        at += len;
    }
}

/// If `datagram` is an RTPS message from participant `prefix` carrying an SPDP DATA
/// submessage, its locators.
fn decode_spdp(datagram: &[u8], prefix: &[u8]) -> Option<SpdpLocators> {
    if datagram.get(0..4)? != b"RTPS" || datagram.get(8..20)? != prefix {
        return None;
    }
    let mut at = 20;
    while at + 4 <= datagram.len() {
        let id = datagram[at];
        let flags = datagram[at + 1];
        let le = flags & 0x01 != 0;
        let len = u16_at(datagram, at + 2, le)? as usize;
        let body_start = at + 4;
        let body_end = if len == 0 {
            datagram.len()
        } else {
            body_start + len
        };
        let body = datagram.get(body_start..body_end)?;
        // DATA from ENTITYID_SPDP_BUILTIN_PARTICIPANT_WRITER.
        if id == 0x15 && body.get(8..12)? == [0x00, 0x01, 0x00, 0xc2] {
            let octets_to_inline_qos = u16_at(body, 2, le)? as usize;
            let mut p = 4 + octets_to_inline_qos;
            if flags & 0x02 != 0 {
                p = parameter_list(body, p, le)?.1;
            }
            if flags & 0x04 == 0 {
                return None;
            }
            let payload = body.get(p..)?;
            let payload_le = match u16::from_be_bytes(payload.get(0..2)?.try_into().ok()?) {
                0x0003 => true,
                0x0002 => false,
                _ => return None,
            };
            let (params, _) = parameter_list(payload, 4, payload_le)?;
            let mut out = SpdpLocators::default();
            for (pid, v) in params {
                let list = match pid {
                    0x0031 => &mut out.default_unicast,
                    0x0032 => &mut out.metatraffic_unicast,
                    0x0033 => &mut out.metatraffic_multicast,
                    0x0048 => &mut out.default_multicast,
                    _ => continue,
                };
                let kind = u32_at(v, 0, payload_le)? as i32;
                let port = u32_at(v, 4, payload_le)?;
                let addr: [u8; 16] = v.get(8..24)?.try_into().ok()?;
                if kind == 1 {
                    let ip = Ipv4Addr::new(addr[12], addr[13], addr[14], addr[15]);
                    list.push(SocketAddrV4::new(ip, port as u16));
                } else {
                    out.other.push((kind, addr));
                }
            }
            return Some(out);
        }
        at = body_end;
    }
    None
}

fn guid_prefix(ctx: &Context) -> Vec<u8> {
    ctx.domain_participant().guid().prefix.as_ref().to_vec()
}

/// The first SPDP announcement from `prefix` that reaches `sock` before `timeout`.
fn wait_for_spdp(sock: &UdpSocket, prefix: &[u8], timeout: Duration) -> Option<SpdpLocators> {
    let deadline = Instant::now() + timeout;
    let mut buf = vec![0u8; 65536];
    while Instant::now() < deadline {
        if let Ok((n, from)) = sock.recv_from(&mut buf) {
            assert!(from.ip().is_loopback(), "datagram from {from}");
            if let Some(l) = decode_spdp(&buf[..n], prefix) {
                return Some(l);
            }
        }
    }
    None
}

fn localhost_cfg(domain_id: u16) -> DiscoveryConfig {
    DiscoveryConfig {
        domain_id,
        range: DiscoveryRange::Localhost,
        static_peers: vec![],
    }
}

#[test]
fn build_context_rejects_a_hand_built_domain_over_232() {
    let cfg = DiscoveryConfig {
        domain_id: 233,
        ..localhost_cfg(0)
    };
    match build_context(&cfg) {
        Err(e @ ContextError::DomainIdOutOfRange { domain_id: 233 }) => {
            assert!(e.to_string().contains("233"));
        }
        other => panic!("{:?}", other.map(|_| "a context")),
    }
}

#[test]
fn localhost_participant_advertises_only_127_0_0_1() {
    install_logger();
    const DOMAIN: u16 = 77;
    let probe = bind_spdp_probe(DOMAIN);
    let mut cfg = localhost_cfg(DOMAIN);
    cfg.static_peers = vec!["unused-peer.invalid".into()];
    let ctx = build_context(&cfg).expect("LOCALHOST context");
    assert_eq!(ctx.domain_id(), DOMAIN);
    assert!(
        logged_containing("unused-peer.invalid"),
        "static peers not used: warned"
    );

    let loc = wait_for_spdp(&probe, &guid_prefix(&ctx), Duration::from_secs(10))
        .expect("the LOCALHOST participant announces itself to the localhost discovery ports");
    eprintln!("LOCALHOST participant's SPDP locators: {loc:?}");
    assert!(!loc.metatraffic_unicast.is_empty(), "{loc:?}");
    assert!(!loc.default_unicast.is_empty(), "{loc:?}");
    for a in loc.metatraffic_unicast.iter().chain(&loc.default_unicast) {
        assert_eq!(
            *a.ip(),
            Ipv4Addr::LOCALHOST,
            "unicast locator {a} in {loc:?}"
        );
    }
    // Multicast locators name the group, not an interface; they appear only if `lo` could join.
    for a in loc
        .metatraffic_multicast
        .iter()
        .chain(&loc.default_multicast)
    {
        assert_eq!(*a.ip(), Ipv4Addr::new(239, 255, 0, 1), "{loc:?}");
    }
    assert!(loc.other.is_empty(), "no IPv6 or other locators: {loc:?}");
    assert!(
        loc.all()
            .all(|a| a.ip().is_loopback() || a.ip().is_multicast())
    );
    // The advertised discovery port is this domain's (the participant took a lower slot).
    let port = loc.metatraffic_unicast[0].port();
    assert!(
        (spdp_unicast_port(DOMAIN, 0)..spdp_unicast_port(DOMAIN, 11)).contains(&port),
        "{port}"
    );
}

/// A node in `ctx` with a publisher and a subscription of `std_msgs/String` on `/discovery_probe`.
struct Probe {
    _node: ros2_client::Node,
    publisher: ros2_client::Publisher<String>,
    subscription: ros2_client::Subscription<String>,
}

fn probe_node(ctx: &Context, name: &str) -> Probe {
    let mut node = ctx
        .new_node(NodeName::new("/", name).unwrap(), NodeOptions::new())
        .unwrap();
    let qos =
        QosProfile::publisher_default().history(ros2_client::qos::History::KeepLast { depth: 50 });
    let topic = node
        .create_topic(
            &Name::new("/", "discovery_probe").unwrap(),
            MessageTypeName::new("std_msgs", "String"),
            &qos,
        )
        .unwrap();
    let publisher = node.create_publisher(&topic, None).unwrap();
    let subscription = node.create_subscription(&topic, None).unwrap();
    Probe {
        _node: node,
        publisher,
        subscription,
    }
}

fn drain(sub: &ros2_client::Subscription<String>, into: &mut Vec<String>) {
    while let Ok(Some((m, _))) = sub.take() {
        into.push(m);
    }
}

#[test]
fn off_announces_nothing_and_exchanges_no_data_with_a_localhost_node() {
    const DOMAIN: u16 = 78;
    let probe = bind_spdp_probe(DOMAIN);
    let off_cfg = DiscoveryConfig {
        range: DiscoveryRange::Off,
        ..localhost_cfg(DOMAIN)
    };
    let off_ctx = build_context(&off_cfg).expect("OFF context");
    let lo_ctx = build_context(&localhost_cfg(DOMAIN)).expect("LOCALHOST context");
    let lo2_ctx = build_context(&localhost_cfg(DOMAIN)).expect("second LOCALHOST context");
    let (off_prefix, lo_prefix) = (guid_prefix(&off_ctx), guid_prefix(&lo_ctx));

    let off = probe_node(&off_ctx, "off_node");
    let lo = probe_node(&lo_ctx, "lo_node");
    let lo2 = probe_node(&lo2_ctx, "lo2_node");

    let (mut got_off, mut got_lo, mut got_lo2) = (Vec::new(), Vec::new(), Vec::new());
    let (mut off_announced, mut lo_announced) = (false, false);
    let mut buf = vec![0u8; 65536];
    let start = Instant::now();
    let mut control_ok_at = None;
    let mut i = 0;
    // Publish from both sides for 11 s (more than RustDDS's 10 s SPDP period), and at least
    // until the LOCALHOST pair has talked.
    while start.elapsed() < Duration::from_secs(20) {
        lo.publisher.publish(format!("from-lo-{i}")).unwrap();
        off.publisher.publish(format!("from-off-{i}")).unwrap();
        i += 1;
        if let Ok((n, _)) = probe.recv_from(&mut buf) {
            off_announced |= decode_spdp(&buf[..n], &off_prefix).is_some();
            lo_announced |= decode_spdp(&buf[..n], &lo_prefix).is_some();
        }
        drain(&off.subscription, &mut got_off);
        drain(&lo.subscription, &mut got_lo);
        drain(&lo2.subscription, &mut got_lo2);
        if control_ok_at.is_none() && got_lo2.iter().any(|m| m.starts_with("from-lo")) {
            control_ok_at = Some(Instant::now());
        }
        if control_ok_at.is_some() && start.elapsed() > Duration::from_secs(11) {
            break;
        }
    }
    eprintln!(
        "OFF test after {:?}: off received {} ({:?}), lo received {} ({:?}), lo2 received {} ({:?}...)",
        start.elapsed(),
        got_off.len(),
        got_off.iter().take(3).collect::<Vec<_>>(),
        got_lo.len(),
        got_lo.iter().take(3).collect::<Vec<_>>(),
        got_lo2.len(),
        got_lo2.iter().take(3).collect::<Vec<_>>()
    );
    // Did the LOCALHOST participant learn even of the OFF one's existence?
    let listener = lo_ctx.domain_participant().status_listener();
    let lo2_prefix = guid_prefix(&lo2_ctx);
    let (mut lo_saw_off, mut lo_saw_lo2) = (false, false);
    while let Some(ev) = listener.try_recv_status() {
        if let DomainParticipantStatusEvent::ParticipantDiscovered { dpd } = ev {
            lo_saw_off |= dpd.guid.prefix.as_ref() == off_prefix.as_slice();
            lo_saw_lo2 |= dpd.guid.prefix.as_ref() == lo2_prefix.as_slice();
        }
    }
    eprintln!(
        "the LOCALHOST participant discovered: the OFF one {lo_saw_off}, the other LOCALHOST one {lo_saw_lo2}"
    );
    // Controls: the LOCALHOST participants announce and talk on this host.
    assert!(
        lo_announced,
        "control: the probe socket hears a LOCALHOST participant"
    );
    assert!(
        lo_saw_lo2,
        "control: LOCALHOST participants discover each other"
    );
    assert!(
        !lo_saw_off,
        "the LOCALHOST participant discovered the OFF one"
    );
    assert!(
        control_ok_at.is_some(),
        "control: LOCALHOST to LOCALHOST delivers"
    );
    // OFF: no announcement, no data in either direction, not even to itself.
    assert!(
        !off_announced,
        "an OFF participant announces itself to nobody"
    );
    assert!(
        !got_lo2.iter().any(|m| m.starts_with("from-off")),
        "OFF → LOCALHOST delivered: {got_lo2:?}"
    );
    assert!(
        !got_lo.iter().any(|m| m.starts_with("from-off")),
        "OFF → LOCALHOST delivered: {got_lo:?}"
    );
    assert!(got_off.is_empty(), "OFF received {got_off:?}");
}

/// Documents a RustDDS 0.15 limitation that the module docs state: a participant whose only
/// locators are unicast loopback ones does not deliver between its own endpoints, so two nodes
/// sharing one LOCALHOST `Context` do not hear each other unless `lo` can multicast (then the
/// participant joins 239.255.0.1 on `lo` and they do). A node in another `Context` of the same
/// process hears them either way. If the no-multicast case starts delivering, RustDDS has fixed
/// this: update the docs of `ros_node::discovery`. Inside `tests/netns.sh` (`FARC_NETNS=1`)
/// `lo` multicasts, so there the test checks the multicast case and asserts that it is the
/// one it checks; the no-multicast case is checked only where `lo` cannot multicast.
#[test]
fn localhost_nodes_in_one_context_hear_each_other_only_if_lo_multicasts_and_always_across_contexts()
{
    const DOMAIN: u16 = 79;
    let probe = bind_spdp_probe(DOMAIN);
    let shared = build_context(&localhost_cfg(DOMAIN)).unwrap();
    // Whether it could join multicast on `lo`, as it tells its peers.
    let multicast = !wait_for_spdp(&probe, &guid_prefix(&shared), Duration::from_secs(10))
        .expect("SPDP of the shared context")
        .default_multicast
        .is_empty();
    if std::env::var("FARC_NETNS").as_deref() == Ok("1") {
        assert!(
            multicast,
            "tests/netns.sh enables multicast on lo, but the participant did not join a group"
        );
    }
    let other = build_context(&localhost_cfg(DOMAIN)).unwrap();
    let a = probe_node(&shared, "node_a");
    let b = probe_node(&shared, "node_b");
    let c = probe_node(&other, "node_c");
    let (mut got_b, mut got_c) = (Vec::new(), Vec::new());
    let start = Instant::now();
    let mut heard_at = None;
    while start.elapsed() < Duration::from_secs(15) {
        a.publisher.publish("from-a".to_string()).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        drain(&b.subscription, &mut got_b);
        drain(&c.subscription, &mut got_c);
        if heard_at.is_none() && !got_c.is_empty() {
            heard_at = Some(Instant::now());
        }
        if heard_at.is_some_and(|t| t.elapsed() > Duration::from_millis(1500)) {
            break;
        }
    }
    eprintln!(
        "lo multicast {multicast}: same context {} samples, other context {}",
        got_b.len(),
        got_c.len()
    );
    assert!(
        heard_at.is_some(),
        "a node in another LOCALHOST context hears node_a"
    );
    if multicast {
        assert!(
            !got_b.is_empty(),
            "with multicast on lo, node_b hears node_a"
        );
    } else {
        assert!(
            got_b.is_empty(),
            "RustDDS limitation gone? node_b got {} samples",
            got_b.len()
        );
    }
}
