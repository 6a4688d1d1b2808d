//! DDS discovery settings from the ROS 2 environment (`ROS_DOMAIN_ID`,
//! `ROS_AUTOMATIC_DISCOVERY_RANGE`, `ROS_STATIC_PEERS`, `ROS_LOCALHOST_ONLY`), resolved as
//! rcl resolves them.
//!
//! Neither ros2-client nor RustDDS reads the ROS environment (`Context::new()` always uses
//! domain 0), so a node reads it here: [`DiscoveryConfig::from_env`] is pure (the environment
//! is a function argument); `ros_node::discovery::build_context` (the DDS shell) creates the
//! DDS participant, and its docs say what it makes of each range.
//!
//! # Environment variables
//!
//! | variable | accepted | unset or empty | invalid |
//! |---|---|---|---|
//! | `ROS_DOMAIN_ID` | decimal `0..=232` (surrounding spaces allowed) | 0 | [`DiscoveryError::DomainIdNotANumber`], [`DiscoveryError::DomainIdOutOfRange`] |
//! | `ROS_AUTOMATIC_DISCOVERY_RANGE` | `SUBNET`, `LOCALHOST`, `OFF`, `SYSTEM_DEFAULT` (exact case) | `SUBNET` | [`DiscoveryError::InvalidRange`] |
//! | `ROS_STATIC_PEERS` | `;`-separated host names or addresses; empty items skipped, items over 255 bytes skipped with a warning | none | — |
//! | `ROS_LOCALHOST_ONLY` (deprecated) | `1` enables; any other non-empty value disables | not set | — |
//!
//! 232 is the largest domain whose RTPS well-known ports (7400 + 250·domain + offsets) fit in
//! 16 bits; Fast DDS and rmw refuse more too. (On Linux, domains 102–214 put the ports in the
//! kernel's ephemeral range; the ROS docs advise 0–101 or 215–232.)
//!
//! Differences from rcl, on purpose: rcl reads `ROS_DOMAIN_ID` with `strtoul(_, _, 0)` and so
//! accepts `0x10` and `12abc` (as 12); here only a whole decimal number passes. rcl warns about
//! an invalid `ROS_AUTOMATIC_DISCOVERY_RANGE` and assumes `LOCALHOST`; here it is an error, also
//! when `ROS_LOCALHOST_ONLY=1` would override it, so that a typo is never silent.
//!
//! # Precedence (as rcl's `rcl_init`)
//!
//! 1. `ROS_LOCALHOST_ONLY=1` wins: the range is `LOCALHOST` whatever
//!    `ROS_AUTOMATIC_DISCOVERY_RANGE` says, and `ROS_STATIC_PEERS` is dropped. If either was set
//!    to something else (a range other than `LOCALHOST`, or any peer), a
//!    [`DiscoveryWarning::LocalhostOnlyOverrides`] is logged.
//! 2. Otherwise `ROS_AUTOMATIC_DISCOVERY_RANGE` (default `SUBNET`).
//! 3. With the range `OFF`, static peers are not read (rcl skips them): a
//!    [`DiscoveryWarning::StaticPeersIgnoredWhenOff`] is logged if any were given.
//!
//! Any non-empty `ROS_LOCALHOST_ONLY` also logs [`DiscoveryWarning::LocalhostOnlyDeprecated`],
//! as rcl does. Warnings go to the `log` crate under this module's path ([`LOG_TARGET`]);
//! [`DiscoveryConfig::from_env_with_warnings`] returns them instead.

use std::fmt;

use thiserror::Error;

/// The `log` target of the warnings of [`DiscoveryConfig::from_env`]: this module's path
/// (`RUST_LOG=ros_conventions::discovery=warn` filters them).
pub const LOG_TARGET: &str = module_path!();

/// `ROS_DOMAIN_ID`.
pub const ENV_DOMAIN_ID: &str = "ROS_DOMAIN_ID";
/// `ROS_AUTOMATIC_DISCOVERY_RANGE`.
pub const ENV_DISCOVERY_RANGE: &str = "ROS_AUTOMATIC_DISCOVERY_RANGE";
/// `ROS_STATIC_PEERS`.
pub const ENV_STATIC_PEERS: &str = "ROS_STATIC_PEERS";
/// `ROS_LOCALHOST_ONLY` (deprecated since ROS 2 Iron).
pub const ENV_LOCALHOST_ONLY: &str = "ROS_LOCALHOST_ONLY";

/// The largest valid domain id (RTPS port mapping in 16 bits; the Fast DDS and rmw limit).
pub const MAX_DOMAIN_ID: u16 = 232;
/// The longest static peer accepted, in bytes (rmw's `RMW_DISCOVERY_OPTIONS_STATIC_PEERS_MAX_LENGTH`
/// minus the C string terminator).
pub const MAX_STATIC_PEER_LEN: usize = 255;

/// How far automatic discovery reaches (`ROS_AUTOMATIC_DISCOVERY_RANGE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum DiscoveryRange {
    /// `OFF`: discover no other participant, even on this host.
    Off,
    /// `LOCALHOST`: only participants on this host.
    Localhost,
    /// `SUBNET` (the default): everything multicast reaches.
    #[default]
    Subnet,
    /// `SYSTEM_DEFAULT`: leave the middleware's own settings alone (RustDDS's defaults, which
    /// are the same as `SUBNET` here).
    SystemDefault,
}

impl DiscoveryRange {
    /// The environment spelling: `"OFF"`, `"LOCALHOST"`, `"SUBNET"`, `"SYSTEM_DEFAULT"`.
    pub fn as_env_str(self) -> &'static str {
        match self {
            DiscoveryRange::Off => "OFF",
            DiscoveryRange::Localhost => "LOCALHOST",
            DiscoveryRange::Subnet => "SUBNET",
            DiscoveryRange::SystemDefault => "SYSTEM_DEFAULT",
        }
    }

    /// Parse the environment spelling (exact, upper case, as rcl).
    pub fn from_env_str(value: &str) -> Result<DiscoveryRange, DiscoveryError> {
        match value {
            "OFF" => Ok(DiscoveryRange::Off),
            "LOCALHOST" => Ok(DiscoveryRange::Localhost),
            "SUBNET" => Ok(DiscoveryRange::Subnet),
            "SYSTEM_DEFAULT" => Ok(DiscoveryRange::SystemDefault),
            _ => Err(DiscoveryError::InvalidRange {
                value: value.to_string(),
            }),
        }
    }
}

impl fmt::Display for DiscoveryRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_env_str())
    }
}

/// The discovery settings of a node, resolved from the environment.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct DiscoveryConfig {
    /// DDS domain, `0..=232` ([`MAX_DOMAIN_ID`]).
    pub domain_id: u16,
    /// Discovery range, after the `ROS_LOCALHOST_ONLY` override.
    pub range: DiscoveryRange,
    /// Static peers from `ROS_STATIC_PEERS`, in order (empty when `ROS_LOCALHOST_ONLY=1` or
    /// the range is `OFF`). For information: RustDDS cannot use them (see the module docs).
    pub static_peers: Vec<String>,
}

/// An invalid environment variable, with its value.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DiscoveryError {
    /// `ROS_DOMAIN_ID` is not a decimal integer.
    #[error("ROS_DOMAIN_ID=`{value}` is not a decimal integer (valid: 0..=232)")]
    DomainIdNotANumber {
        /// The value, as set.
        value: String,
    },
    /// `ROS_DOMAIN_ID` is larger than [`MAX_DOMAIN_ID`].
    #[error(
        "ROS_DOMAIN_ID=`{value}` is out of range: valid domains are 0..=232 (the RTPS ports of \
         larger ones do not fit in 16 bits)"
    )]
    DomainIdOutOfRange {
        /// The value, as set.
        value: String,
    },
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE` is not one of the four values.
    #[error(
        "ROS_AUTOMATIC_DISCOVERY_RANGE=`{value}` is not one of SUBNET, LOCALHOST, OFF, \
         SYSTEM_DEFAULT"
    )]
    InvalidRange {
        /// The value, as set.
        value: String,
    },
}

/// A questionable but accepted combination of environment variables.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DiscoveryWarning {
    /// `ROS_LOCALHOST_ONLY` is set (to any non-empty value): it is deprecated.
    LocalhostOnlyDeprecated {
        /// Its value.
        value: String,
    },
    /// `ROS_LOCALHOST_ONLY=1` overrides a conflicting `ROS_AUTOMATIC_DISCOVERY_RANGE` and
    /// drops `ROS_STATIC_PEERS`.
    LocalhostOnlyOverrides {
        /// The overridden range, if one other than `LOCALHOST` was set.
        range: Option<DiscoveryRange>,
        /// The dropped static peers.
        dropped_peers: Vec<String>,
    },
    /// `ROS_STATIC_PEERS` is set but the range is `OFF`, so the peers are not used.
    StaticPeersIgnoredWhenOff {
        /// The ignored peers.
        peers: Vec<String>,
    },
    /// A static peer longer than [`MAX_STATIC_PEER_LEN`] bytes was skipped (as rcl).
    StaticPeerTooLong {
        /// The skipped peer.
        peer: String,
    },
}

impl fmt::Display for DiscoveryWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DiscoveryWarning::LocalhostOnlyDeprecated { value } => write!(
                f,
                "ROS_LOCALHOST_ONLY={value} is deprecated (honored if 1); use \
                 ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS instead"
            ),
            DiscoveryWarning::LocalhostOnlyOverrides {
                range,
                dropped_peers,
            } => {
                write!(f, "ROS_LOCALHOST_ONLY=1 wins:")?;
                if let Some(range) = range {
                    write!(
                        f,
                        " ROS_AUTOMATIC_DISCOVERY_RANGE={range} is ignored (LOCALHOST used)"
                    )?;
                }
                if !dropped_peers.is_empty() {
                    write!(f, " ROS_STATIC_PEERS {dropped_peers:?} are ignored")?;
                }
                Ok(())
            }
            DiscoveryWarning::StaticPeersIgnoredWhenOff { peers } => write!(
                f,
                "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: ROS_STATIC_PEERS {peers:?} are ignored"
            ),
            DiscoveryWarning::StaticPeerTooLong { peer } => write!(
                f,
                "static peer `{peer}` in ROS_STATIC_PEERS is longer than {MAX_STATIC_PEER_LEN} \
                 bytes; skipped"
            ),
        }
    }
}

impl DiscoveryConfig {
    /// Resolve the settings from an environment lookup (`get("ROS_DOMAIN_ID")` etc.; use
    /// `|k| std::env::var(k).ok()` for the process environment, or
    /// [`DiscoveryConfig::from_process_env`]). Warnings are logged with `log::warn!`.
    pub fn from_env(
        get: impl Fn(&str) -> Option<String>,
    ) -> Result<DiscoveryConfig, DiscoveryError> {
        let (cfg, warnings) = Self::from_env_with_warnings(get)?;
        for w in &warnings {
            log::warn!(target: LOG_TARGET, "{w}");
        }
        Ok(cfg)
    }

    /// As [`DiscoveryConfig::from_env`], returning the warnings instead of logging them.
    pub fn from_env_with_warnings(
        get: impl Fn(&str) -> Option<String>,
    ) -> Result<(DiscoveryConfig, Vec<DiscoveryWarning>), DiscoveryError> {
        let non_empty = |k: &str| get(k).filter(|v| !v.is_empty());
        let mut warnings = Vec::new();

        let domain_id = match non_empty(ENV_DOMAIN_ID) {
            None => 0,
            Some(v) => parse_domain_id(&v)?,
        };
        let range = non_empty(ENV_DISCOVERY_RANGE)
            .map(|v| DiscoveryRange::from_env_str(&v))
            .transpose()?;
        let mut peers = Vec::new();
        for peer in non_empty(ENV_STATIC_PEERS).unwrap_or_default().split(';') {
            if peer.is_empty() {
                continue;
            }
            if peer.len() > MAX_STATIC_PEER_LEN {
                warnings.push(DiscoveryWarning::StaticPeerTooLong {
                    peer: peer.to_string(),
                });
            } else {
                peers.push(peer.to_string());
            }
        }
        let localhost_only = non_empty(ENV_LOCALHOST_ONLY);
        if let Some(v) = &localhost_only {
            warnings.push(DiscoveryWarning::LocalhostOnlyDeprecated { value: v.clone() });
        }

        let cfg = if localhost_only.as_deref() == Some("1") {
            let overridden = range.filter(|r| *r != DiscoveryRange::Localhost);
            if overridden.is_some() || !peers.is_empty() {
                warnings.push(DiscoveryWarning::LocalhostOnlyOverrides {
                    range: overridden,
                    dropped_peers: peers,
                });
            }
            DiscoveryConfig {
                domain_id,
                range: DiscoveryRange::Localhost,
                static_peers: Vec::new(),
            }
        } else {
            let range = range.unwrap_or_default();
            if range == DiscoveryRange::Off && !peers.is_empty() {
                warnings.push(DiscoveryWarning::StaticPeersIgnoredWhenOff {
                    peers: std::mem::take(&mut peers),
                });
            }
            DiscoveryConfig {
                domain_id,
                range,
                static_peers: peers,
            }
        };
        Ok((cfg, warnings))
    }

    /// [`DiscoveryConfig::from_env`] on the process environment.
    pub fn from_process_env() -> Result<DiscoveryConfig, DiscoveryError> {
        Self::from_env(|k| std::env::var(k).ok())
    }
}

fn parse_domain_id(value: &str) -> Result<u16, DiscoveryError> {
    let digits = value.trim();
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Err(DiscoveryError::DomainIdNotANumber {
            value: value.to_string(),
        });
    }
    match digits.parse::<u64>() {
        Ok(d) if d <= u64::from(MAX_DOMAIN_ID) => Ok(d as u16),
        _ => Err(DiscoveryError::DomainIdOutOfRange {
            value: value.to_string(),
        }),
    }
}
