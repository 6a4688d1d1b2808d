//! The QoS profiles a rosbag2 bag stores per topic (`offered_qos_profiles`):
//! one per publisher seen by the recorder.
//!
//! Three spellings exist and all are read: metadata version 9 stores a YAML
//! list of maps with lower-case names (`reliability: reliable`); versions 4–8
//! store that list as a YAML *string* with rmw's integer enums
//! (`reliability: 1`); MCAP channels and sqlite3 `topics` rows store the
//! YAML string of the bag's version. Written: the version 9 form.

use yaml_rust2::Yaml;
use yaml_rust2::yaml::Hash;

/// A time in a QoS profile (deadline, lifespan, lease), as rmw's
/// `{sec, nsec}`. `INFINITE` is rmw's `RMW_DURATION_INFINITE`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QosTime {
    /// Seconds.
    pub sec: i64,
    /// Nanoseconds.
    pub nsec: i64,
}

impl QosTime {
    /// `RMW_DURATION_INFINITE` as rclpy and rosbag2 write it.
    pub const INFINITE: QosTime = QosTime {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
}

/// One offered QoS profile. Enumerations are kept as rmw's lower-case names
/// (`"reliable"`, `"best_effort"`, `"volatile"`, `"transient_local"`,
/// `"keep_last"`, `"automatic"`, …); integers of older bags are mapped to them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct QosProfile {
    /// `keep_last`, `keep_all`, `system_default` or `unknown`.
    pub history: String,
    /// History depth (0 when not known, as publishers' info reports it).
    pub depth: u64,
    /// `reliable`, `best_effort`, `system_default`, `unknown` or `best_available`.
    pub reliability: String,
    /// `volatile`, `transient_local`, `system_default`, `unknown` or `best_available`.
    pub durability: String,
    /// Deadline.
    pub deadline: QosTime,
    /// Lifespan.
    pub lifespan: QosTime,
    /// `automatic`, `manual_by_topic`, `system_default`, `unknown` or `best_available`.
    pub liveliness: String,
    /// Liveliness lease duration.
    pub liveliness_lease_duration: QosTime,
    /// rmw's `avoid_ros_namespace_conventions`.
    pub avoid_ros_namespace_conventions: bool,
}

impl QosProfile {
    /// A keep-last profile with `depth`, the given reliability and durability
    /// names, infinite times and automatic liveliness (what our writers offer).
    pub fn keep_last(depth: u64, reliability: &str, durability: &str) -> QosProfile {
        QosProfile {
            history: "keep_last".into(),
            depth,
            reliability: reliability.into(),
            durability: durability.into(),
            deadline: QosTime::INFINITE,
            lifespan: QosTime::INFINITE,
            liveliness: "automatic".into(),
            liveliness_lease_duration: QosTime::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }

    /// The profile of one of our writers, from its description in `msgs::topics`.
    pub fn from_msgs(qos: &msgs::topics::Qos) -> QosProfile {
        use msgs::topics::{Durability, Reliability};
        QosProfile::keep_last(
            qos.depth as u64,
            match qos.reliability {
                Reliability::Reliable => "reliable",
                Reliability::BestEffort => "best_effort",
            },
            match qos.durability {
                Durability::Volatile => "volatile",
                Durability::TransientLocal => "transient_local",
            },
        )
    }

    pub(crate) fn to_yaml(&self) -> Yaml {
        let mut h = Hash::new();
        let mut put = |k: &str, v: Yaml| {
            h.insert(Yaml::String(k.into()), v);
        };
        put("history", Yaml::String(self.history.clone()));
        put("depth", Yaml::Integer(self.depth as i64));
        put("reliability", Yaml::String(self.reliability.clone()));
        put("durability", Yaml::String(self.durability.clone()));
        put("deadline", time_yaml(self.deadline));
        put("lifespan", time_yaml(self.lifespan));
        put("liveliness", Yaml::String(self.liveliness.clone()));
        put(
            "liveliness_lease_duration",
            time_yaml(self.liveliness_lease_duration),
        );
        put(
            "avoid_ros_namespace_conventions",
            Yaml::Boolean(self.avoid_ros_namespace_conventions),
        );
        Yaml::Hash(h)
    }
}

fn time_yaml(t: QosTime) -> Yaml {
    let mut h = Hash::new();
    h.insert(Yaml::String("sec".into()), Yaml::Integer(t.sec));
    h.insert(Yaml::String("nsec".into()), Yaml::Integer(t.nsec));
    Yaml::Hash(h)
}

/// The YAML text of a list of profiles (the form MCAP channel metadata and
/// sqlite3 `topics.offered_qos_profiles` hold).
pub fn profiles_to_string(profiles: &[QosProfile]) -> String {
    let list = Yaml::Array(profiles.iter().map(QosProfile::to_yaml).collect());
    crate::metadata::emit(&list)
}

/// Parses `offered_qos_profiles` in any of its spellings: a YAML list, or a
/// string holding one (empty string = no profiles).
pub fn parse_profiles(y: &Yaml) -> Result<Vec<QosProfile>, String> {
    match y {
        Yaml::Array(items) => items.iter().map(parse_profile).collect(),
        Yaml::String(s) => parse_profiles_str(s),
        Yaml::Null | Yaml::BadValue => Ok(Vec::new()),
        other => Err(format!(
            "offered_qos_profiles: expected a list, got {other:?}"
        )),
    }
}

/// Parses the YAML text of a list of profiles.
pub fn parse_profiles_str(s: &str) -> Result<Vec<QosProfile>, String> {
    if s.trim().is_empty() {
        return Ok(Vec::new());
    }
    let docs = yaml_rust2::YamlLoader::load_from_str(s)
        .map_err(|e| format!("offered_qos_profiles is not YAML: {e}"))?;
    match docs.first() {
        None => Ok(Vec::new()),
        Some(Yaml::String(_)) => Err("offered_qos_profiles: nested string".into()),
        Some(y) => parse_profiles(y),
    }
}

fn enum_name(y: &Yaml, field: &str, names: &[&str]) -> Result<String, String> {
    match y {
        Yaml::String(s) => Ok(s.to_lowercase()),
        Yaml::Integer(i) => names
            .get(*i as usize)
            .map(|s| (*s).to_string())
            .ok_or_else(|| format!("{field}: unknown value {i}")),
        Yaml::BadValue => Ok("unknown".into()),
        other => Err(format!(
            "{field}: expected a name or integer, got {other:?}"
        )),
    }
}

fn time(y: &Yaml, field: &str) -> Result<QosTime, String> {
    match y {
        Yaml::BadValue => Ok(QosTime::INFINITE),
        Yaml::Hash(_) => Ok(QosTime {
            sec: y["sec"]
                .as_i64()
                .ok_or_else(|| format!("{field}.sec missing"))?,
            nsec: y["nsec"]
                .as_i64()
                .ok_or_else(|| format!("{field}.nsec missing"))?,
        }),
        other => Err(format!("{field}: expected {{sec, nsec}}, got {other:?}")),
    }
}

fn parse_profile(y: &Yaml) -> Result<QosProfile, String> {
    // rmw's enum values, in order (rmw/types.h).
    const HISTORY: [&str; 4] = ["system_default", "keep_last", "keep_all", "unknown"];
    const RELIABILITY: [&str; 5] = [
        "system_default",
        "reliable",
        "best_effort",
        "unknown",
        "best_available",
    ];
    const DURABILITY: [&str; 5] = [
        "system_default",
        "transient_local",
        "volatile",
        "unknown",
        "best_available",
    ];
    const LIVELINESS: [&str; 6] = [
        "system_default",
        "automatic",
        "manual_by_node",
        "manual_by_topic",
        "unknown",
        "best_available",
    ];
    if !matches!(y, Yaml::Hash(_)) {
        return Err(format!("a QoS profile must be a map, got {y:?}"));
    }
    Ok(QosProfile {
        history: enum_name(&y["history"], "history", &HISTORY)?,
        depth: y["depth"].as_i64().unwrap_or(0).max(0) as u64,
        reliability: enum_name(&y["reliability"], "reliability", &RELIABILITY)?,
        durability: enum_name(&y["durability"], "durability", &DURABILITY)?,
        deadline: time(&y["deadline"], "deadline")?,
        lifespan: time(&y["lifespan"], "lifespan")?,
        liveliness: enum_name(&y["liveliness"], "liveliness", &LIVELINESS)?,
        liveliness_lease_duration: time(
            &y["liveliness_lease_duration"],
            "liveliness_lease_duration",
        )?,
        avoid_ros_namespace_conventions: y["avoid_ros_namespace_conventions"]
            .as_bool()
            .unwrap_or(false),
    })
}
