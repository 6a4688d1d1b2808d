//! ROS 2 command-line arguments and parameter files, parsed the way `rcl` parses them.
//!
//! Pure code: no DDS. [`RosArgs::parse`] takes the process's `argv` (program name first, as
//! from `std::env::args()`), reads every `--params-file`, and resolves which parameters,
//! remaps, node name and namespace apply to this node.
//!
//! # Supported syntax
//!
//! ```text
//! my_node [node args...] --ros-args [ROS args...] [--] [node args...] [--ros-args ...]
//! ```
//!
//! - Arguments outside a `--ros-args ... [--]` section are the node's own and are returned
//!   untouched, program name first, in [`RosArgs::node_args`] (hand them to clap's
//!   `parse_from`). A `--` outside a section is an ordinary node argument; inside one it ends
//!   the section. There may be several sections.
//! - `-p name:=value`, `--param name:=value`: set a parameter of every node of the process.
//!   `-p node:name:=value` sets it only for the node whose fully qualified name is `/node`
//!   (rcl stores the rule under the key `node`, and a key without a leading `/` matches only
//!   a node in the root namespace; to target `/ns/node` use a parameter file with key
//!   `/ns/node` or `/**/node`). Nested names use dots: `-p fuzzy.width:=2.0`.
//! - `--params-file FILE`: a ROS 2 parameter file (below). Repeatable.
//! - `-r from:=to`, `--remap from:=to`: remap a topic or service name. `from` and `to` may be
//!   absolute (`/a/b`), relative (`b`, resolved against the node's namespace) or private
//!   (`~/b`, resolved to `/<ns>/<node>/b`), with the substitutions `{node}`, `{ns}` and
//!   `{namespace}`. `rostopic://from:=to` applies to topics only, `rosservice://from:=to` to
//!   services only. Wildcards in `from` are rejected (rcl does not implement them either).
//! - `-r __node:=name` (or `__name:=name`): rename the node. `-r __ns:=/namespace`: move it
//!   (the namespace must be absolute).
//! - `-r node:from:=to`, `-r node:__node:=name`, `-r node:__ns:=/ns`: the same, applied only
//!   when the node's name is `node`. For `__node`/`__ns` the prefix is compared with the
//!   node's original name, for topic and service remaps with its name after `__node` (as in
//!   rcl).
//! - Accepted and ignored (recorded in [`RosArgs::ignored`]): `--log-level LEVEL` (also
//!   `--log-level logger:=level`), `--log-config-file FILE`, `--log-file-name PREFIX`,
//!   `-e`/`--enclave ENCLAVE`, `--enable-`/`--disable-` `stdout-logs`, `rosout-logs` and
//!   `external-lib-logs`. Logging goes through the `log` crate and security is not enabled,
//!   so these change nothing.
//! - Any other argument inside a section is an error, [`ArgsError::UnknownRosArgs`], naming
//!   every such argument. A flag without its value is [`ArgsError::MissingValue`].
//!
//! # Parameter values (`-p` values and file values)
//!
//! Values are [`Value`]s, the one parameter value type of the parameter store
//! ([`crate::params`]); parsing never produces [`Value::NotSet`].
//!
//! Typed as rcl's YAML parameter parser types them, which is YAML 1.1-like and not YAML
//! 1.2's core schema:
//!
//! | text | type |
//! |---|---|
//! | `true True TRUE yes Yes YES y Y on On ON` (unquoted) | bool `true` |
//! | `false False FALSE no No NO n N off Off OFF` (unquoted) | bool `false` |
//! | unquoted text that C's `strtoll(s, _, 0)` reads whole: `3`, `-7`, `0x1F` (hex), `017` (octal, = 15) | integer |
//! | unquoted text that C's `strtod` reads whole: `2.5`, `3.0`, `1e-3`, `.5`, `inf`, `.nan`, `-.inf` | double |
//! | anything else, anything quoted (`'3'`, `"true"`), or tagged `!!str` | string |
//! | a sequence, flow `[1.0, 2.0]` or block (`- a`), of one element type | bool / integer / double / string array |
//!
//! So `3` is an integer and `3.0` a double. An integer too large for `i64` becomes a double
//! (as with `strtoll`'s range error), and `08` is the double 8.0 (not octal, but `strtod`
//! accepts it). Arrays must be homogeneous: like rcl, `[1.0, 0, 2.0]` is an error (write
//! `0.0`), not a double array. Empty arrays are rejected (their type can't be inferred), as are
//! empty unquoted values, nested sequences, and aliases. `~` and `null` are the strings `"~"`
//! and `"null"`, as in rcl. Byte arrays have no YAML syntax; [`Value::ByteArray`] exists
//! for values set from code. Not reproduced: C's hexadecimal floats (`0x1p3` is a string here).
//!
//! # Parameter files
//!
//! ```yaml
//! /**:                      # every node
//!   ros__parameters:
//!     use_sim_time: false
//! /arm/farc_controller:     # one node, fully qualified
//!   ros__parameters:
//!     gains: [10.0, 5.0]
//!     fuzzy:                # nested mappings flatten to dotted names:
//!       width: 2.0          #   fuzzy.width
//! arm:                      # nested keys form the node name too: /arm/plant_sim
//!   plant_sim:
//!     ros__parameters:
//!       dt: 0.001
//! ```
//!
//! Keys above `ros__parameters` form a node name; a key without a leading `/` gets one, so a
//! plain `node` matches only `/node`. A segment `*` matches exactly one name segment and `**`
//! any number (zero or more): `/**` matches every node, `/**/node` a node called `node` in any
//! namespace, `/*/node` one in a one-level namespace, `/arm/*` every node directly in `/arm`
//! (rclcpp turns `/*` into the regex `(/\w+)` and `/**` into `(/\w+)*`). Keys are matched
//! against the node's final name, after `__node` and `__ns`.
//!
//! # Precedence
//!
//! - Parameters: rcl merges every `--params-file` and every `-p` rule, in command-line order,
//!   into one table of node-key entries (`-p x:=1` goes into the entry `/**`, `-p node:x:=1`
//!   into the entry `node`). Within one entry a later assignment replaces an earlier one. The
//!   node then applies the entries that match it in the order each entry was first created,
//!   later entries winning. So `-p` does **not** win over files regardless of order, and a
//!   later file does not always win either: with a file holding `/**: {x: 1}` then
//!   `/node: {x: 5}`, a later `-p x:=2` updates the earlier `/**` entry and `/node` still gives
//!   5; `-p x:=2` before `--params-file` that sets `x` in `/**` is replaced by the file. This
//!   module reproduces that exactly; [`RosArgs::params`] lists the assignments in that
//!   application order (a name may repeat; the last wins, see [`RosArgs::param`]).
//! - Remaps (`__node`, `__ns`, topics, services): the **first** rule that applies wins, as in
//!   rcl.
//!
//! # Example
//!
//! ```
//! use ros_conventions::args::RosArgs;
//! use ros_conventions::params::Value;
//!
//! let argv: Vec<String> = [
//!     "farc_controller", "--verbose", "--ros-args",
//!     "-p", "gain:=2.5", "-r", "__ns:=/arm", "-r", "cmd:=torque_cmd", "--", "extra",
//! ]
//! .iter()
//! .map(|s| s.to_string())
//! .collect();
//! let args = RosArgs::parse(&argv, "farc_controller", "/").unwrap();
//! assert_eq!(args.node_args, ["farc_controller", "--verbose", "extra"]);
//! assert_eq!(args.fully_qualified_node_name(), "/arm/farc_controller");
//! assert_eq!(args.param("gain"), Some(&Value::Double(2.5)));
//! assert_eq!(args.remap_topic("cmd"), "/arm/torque_cmd");
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use thiserror::Error;
use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser, Tag};
use yaml_rust2::scanner::{Marker, TScalarStyle};

use crate::params::Value;

/// The flag that opens a section of ROS arguments.
pub const ROS_ARGS_FLAG: &str = "--ros-args";
/// The token that closes a section of ROS arguments.
pub const ROS_ARGS_END: &str = "--";
/// The parameter-file key under which a node's parameters sit.
pub const PARAMS_KEY: &str = "ros__parameters";

// ---------------------------------------------------------------------------------------------
// Parameter values
// ---------------------------------------------------------------------------------------------

/// The name of `value`'s type in this module's messages (`"bool"`, `"integer"`, `"double"`,
/// `"string"`, `"bool array"`, ...).
fn type_name(value: &Value) -> &'static str {
    match value {
        Value::NotSet => "not set",
        Value::Boolean(_) => "bool",
        Value::Integer(_) => "integer",
        Value::Double(_) => "double",
        Value::String(_) => "string",
        Value::BooleanArray(_) => "bool array",
        Value::IntegerArray(_) => "integer array",
        Value::DoubleArray(_) => "double array",
        Value::StringArray(_) => "string array",
        Value::ByteArray(_) => "byte array",
    }
}

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// What can go wrong in [`RosArgs::parse`]. Every variant carries the offending text.
#[derive(Debug, Error)]
pub enum ArgsError {
    /// Arguments inside a `--ros-args` section that are not ROS arguments (all of them, in
    /// order).
    #[error("unknown ROS argument(s) inside --ros-args: {}", quote_all(.args))]
    UnknownRosArgs {
        /// The unknown arguments, as given.
        args: Vec<String>,
    },
    /// A flag that takes a value is the last argument.
    #[error("`{flag}` is the last argument: it needs {expected}")]
    MissingValue {
        /// The flag, e.g. `-p`.
        flag: String,
        /// What should have followed, e.g. `a parameter rule name:=value`.
        expected: &'static str,
    },
    /// A `-r`/`--remap` rule that does not parse.
    #[error("invalid remap rule `{rule}`: {reason}")]
    InvalidRemapRule {
        /// The rule, as given.
        rule: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A `-p`/`--param` rule that does not parse (name or YAML value).
    #[error("invalid parameter rule `{rule}`: {reason}")]
    InvalidParamRule {
        /// The rule, as given.
        rule: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A `--params-file` that cannot be read.
    #[error("cannot read parameter file `{}`: {source}", .path.display())]
    ParamFileRead {
        /// The path, as given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A `--params-file` whose content is invalid (YAML syntax, structure, key or value).
    #[error("parameter file `{}`, line {line}: {reason} (at `{text}`)", .path.display())]
    ParamFile {
        /// The path, as given.
        path: PathBuf,
        /// 1-based line of the offending text.
        line: usize,
        /// The offending key or value (or, for a syntax error, the source line).
        text: String,
        /// Why it is invalid.
        reason: String,
    },
    /// The default node name passed to [`RosArgs::parse`] is not a valid node name.
    #[error("invalid node name `{name}`: {reason}")]
    InvalidNodeName {
        /// The name.
        name: String,
        /// Why it is invalid.
        reason: String,
    },
    /// The default namespace passed to [`RosArgs::parse`] is not a valid namespace.
    #[error("invalid namespace `{namespace}`: {reason}")]
    InvalidNamespace {
        /// The namespace.
        namespace: String,
        /// Why it is invalid.
        reason: String,
    },
}

fn quote_all(args: &[String]) -> String {
    args.iter()
        .map(|a| format!("`{a}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

// ---------------------------------------------------------------------------------------------
// The parsed arguments
// ---------------------------------------------------------------------------------------------

/// A node's command line, split and resolved as rcl does. See the [module docs](self) for the
/// syntax and the precedence rules.
#[derive(Debug, Clone, PartialEq)]
pub struct RosArgs {
    /// The arguments outside `--ros-args` sections, program name first, untouched.
    pub node_args: Vec<String>,
    /// The node name set by the first applicable `__node:=` rule, or `None` if none applies
    /// (the default name stands; see [`RosArgs::effective_node_name`]).
    pub node_name: Option<String>,
    /// The absolute namespace set by the first applicable `__ns:=` rule, or `None` if none
    /// applies (see [`RosArgs::effective_namespace`]).
    pub namespace: Option<String>,
    /// The topic and service remap rules that apply to this node, in command-line order, as
    /// `(from, to)` written on the command line without the node prefix (`from` keeps a
    /// `rostopic://` or `rosservice://` scheme). The first matching rule wins.
    pub remaps: Vec<(String, String)>,
    /// The parameter assignments that apply to this node, in application order; a name may
    /// appear more than once and the later one wins ([`RosArgs::param`],
    /// [`RosArgs::effective_params`]).
    pub params: Vec<(String, Value)>,
    /// The `--params-file` paths, in command-line order (all were read).
    pub params_files: Vec<PathBuf>,
    /// Accepted but ignored ROS arguments (`--log-level debug`, `--enclave /e`, ...), flags
    /// and values in order.
    pub ignored: Vec<String>,
    default_node_name: String,
    default_namespace: String,
}

/// Which names a remap rule applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scheme {
    Any,
    Topic,
    Service,
}

#[derive(Debug, Clone)]
enum RuleKind {
    NodeName,
    Namespace,
    Name { written_from: String },
}

#[derive(Debug, Clone)]
struct RemapRule {
    node: Option<String>,
    kind: RuleKind,
    to: String,
}

impl RosArgs {
    /// Parse `argv` (program name first, as from `std::env::args()`) for a node whose name
    /// and namespace in the code are `default_node_name` and `default_namespace` (`""` or
    /// `"/"` for the root; a relative namespace gets a leading `/`).
    ///
    /// Reads every `--params-file` (relative paths against the current directory) and keeps
    /// the parameters and remaps that apply to the node after `__node`/`__ns` remapping.
    pub fn parse(
        argv: &[String],
        default_node_name: &str,
        default_namespace: &str,
    ) -> Result<RosArgs, ArgsError> {
        validate_node_name(default_node_name).map_err(|reason| ArgsError::InvalidNodeName {
            name: default_node_name.to_string(),
            reason,
        })?;
        let default_namespace = normalize_namespace(default_namespace)?;

        let mut node_args = Vec::new();
        let mut rules: Vec<RemapRule> = Vec::new();
        let mut store = ParamStore::default();
        let mut params_files = Vec::new();
        let mut unknown = Vec::new();
        let mut ignored = Vec::new();

        let mut in_ros = false;
        let mut i = 0;
        while i < argv.len() {
            let arg = argv[i].as_str();
            if i == 0 {
                node_args.push(arg.to_string());
                i += 1;
                continue;
            }
            if !in_ros {
                if arg == ROS_ARGS_FLAG {
                    in_ros = true;
                } else {
                    node_args.push(arg.to_string());
                }
                i += 1;
                continue;
            }
            let value = |expected: &'static str| {
                argv.get(i + 1)
                    .map(String::as_str)
                    .ok_or(ArgsError::MissingValue {
                        flag: arg.to_string(),
                        expected,
                    })
            };
            match arg {
                ROS_ARGS_FLAG => {}
                ROS_ARGS_END => in_ros = false,
                "-r" | "--remap" => {
                    rules.push(parse_remap_rule(value("a remap rule from:=to")?)?);
                    i += 1;
                }
                "-p" | "--param" => {
                    parse_param_rule(value("a parameter rule name:=value")?, &mut store)?;
                    i += 1;
                }
                "--params-file" => {
                    let path = Path::new(value("a parameter file path")?);
                    load_params_file(path, &mut store)?;
                    params_files.push(path.to_path_buf());
                    i += 1;
                }
                "--log-level" | "--log-config-file" | "--log-file-name" | "-e" | "--enclave" => {
                    let v = value("a value")?;
                    ignored.push(arg.to_string());
                    ignored.push(v.to_string());
                    i += 1;
                }
                "--enable-stdout-logs"
                | "--disable-stdout-logs"
                | "--enable-rosout-logs"
                | "--disable-rosout-logs"
                | "--enable-external-lib-logs"
                | "--disable-external-lib-logs" => ignored.push(arg.to_string()),
                _ => unknown.push(arg.to_string()),
            }
            i += 1;
        }
        if !unknown.is_empty() {
            return Err(ArgsError::UnknownRosArgs { args: unknown });
        }

        let applies = |rule: &RemapRule, name: &str| rule.node.as_deref().is_none_or(|n| n == name);
        let node_name = rules
            .iter()
            .find(|r| matches!(r.kind, RuleKind::NodeName) && applies(r, default_node_name))
            .map(|r| r.to.clone());
        let namespace = rules
            .iter()
            .find(|r| matches!(r.kind, RuleKind::Namespace) && applies(r, default_node_name))
            .map(|r| r.to.clone());
        let final_name = node_name
            .as_deref()
            .unwrap_or(default_node_name)
            .to_string();
        let remaps = rules
            .iter()
            .filter(|r| applies(r, &final_name))
            .filter_map(|r| match &r.kind {
                RuleKind::Name { written_from } => Some((written_from.clone(), r.to.clone())),
                _ => None,
            })
            .collect();

        let mut args = RosArgs {
            node_args,
            node_name,
            namespace,
            remaps,
            params: Vec::new(),
            params_files,
            ignored,
            default_node_name: default_node_name.to_string(),
            default_namespace,
        };
        args.params = store.resolve(&args.fully_qualified_node_name());
        Ok(args)
    }

    /// The node's name: the `__node` remap if any, else the default given to
    /// [`RosArgs::parse`].
    pub fn effective_node_name(&self) -> &str {
        self.node_name.as_deref().unwrap_or(&self.default_node_name)
    }

    /// The node's absolute namespace: the `__ns` remap if any, else the (normalized) default
    /// given to [`RosArgs::parse`]. The root namespace is `"/"`.
    pub fn effective_namespace(&self) -> &str {
        self.namespace.as_deref().unwrap_or(&self.default_namespace)
    }

    /// `/<namespace>/<node>` (`/<node>` in the root namespace), after remapping.
    pub fn fully_qualified_node_name(&self) -> String {
        join_ns(self.effective_namespace(), self.effective_node_name())
    }

    /// The value the node gets for parameter `name` from the command line and parameter
    /// files (the last assignment in [`RosArgs::params`]), if any.
    pub fn param(&self, name: &str) -> Option<&Value> {
        self.params
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
    }

    /// Every parameter the node gets, each with its final value, sorted by name.
    pub fn effective_params(&self) -> BTreeMap<String, Value> {
        self.params.iter().cloned().collect()
    }

    /// Expand a topic or service name as the node sees it (absolute, relative or `~`-private,
    /// with `{node}`/`{ns}`/`{namespace}` substitutions) to a fully qualified name, without
    /// remapping. The name is not validated.
    pub fn expand_name(&self, name: &str) -> String {
        expand_name(name, self.effective_node_name(), self.effective_namespace())
    }

    /// The fully qualified name under which the node must use topic `name`: expanded as in
    /// [`RosArgs::expand_name`], then replaced by the first remap rule (not marked
    /// `rosservice://`) whose expanded `from` equals it. The name is not validated (an invalid
    /// name comes back expanded and is rejected later by `ros2_client::Name`).
    pub fn remap_topic(&self, name: &str) -> String {
        self.remap(name, Scheme::Topic)
    }

    /// As [`RosArgs::remap_topic`], for a service name (skips rules marked `rostopic://`).
    pub fn remap_service(&self, name: &str) -> String {
        self.remap(name, Scheme::Service)
    }

    fn remap(&self, name: &str, kind: Scheme) -> String {
        let full = self.expand_name(name);
        for (from, to) in &self.remaps {
            let (scheme, from) = split_scheme(from);
            if scheme != Scheme::Any && scheme != kind {
                continue;
            }
            if self.expand_name(from) == full {
                return self.expand_name(to);
            }
        }
        full
    }
}

// ---------------------------------------------------------------------------------------------
// Names
// ---------------------------------------------------------------------------------------------

fn join_ns(ns: &str, name: &str) -> String {
    if ns == "/" {
        format!("/{name}")
    } else {
        format!("{ns}/{name}")
    }
}

fn expand_name(name: &str, node: &str, ns: &str) -> String {
    let name = name
        .replace("{node}", node)
        .replace("{namespace}", ns)
        .replace("{ns}", ns);
    // A substituted absolute namespace in the middle of a name can double slashes.
    let name = if name.starts_with('/') {
        name
    } else if let Some(rest) = name.strip_prefix('~') {
        format!("{}{rest}", join_ns(ns, node))
    } else {
        format!("{}/{name}", if ns == "/" { "" } else { ns })
    };
    let mut out = String::with_capacity(name.len());
    for c in name.chars() {
        if !(c == '/' && out.ends_with('/')) {
            out.push(c);
        }
    }
    out
}

/// One name token: `[A-Za-z_][A-Za-z0-9_]*`.
fn check_token(tok: &str, what: &str) -> Result<(), String> {
    let mut chars = tok.chars();
    match chars.next() {
        None => Err(format!("{what} has an empty segment")),
        Some(c) if c.is_ascii_digit() => Err(format!("{what} segment `{tok}` starts with a digit")),
        Some(c) if !(c.is_ascii_alphanumeric() || c == '_') => {
            Err(format!("{what} segment `{tok}` has the character `{c}`"))
        }
        Some(_) => match chars.find(|c| !(c.is_ascii_alphanumeric() || *c == '_')) {
            Some(c) => Err(format!("{what} segment `{tok}` has the character `{c}`")),
            None => Ok(()),
        },
    }
}

fn validate_node_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("a node name can't be empty".into());
    }
    check_token(name, "node name")
}

/// An absolute namespace: `/` or `/a/b` of valid tokens.
fn validate_abs_namespace(ns: &str) -> Result<(), String> {
    let Some(rest) = ns.strip_prefix('/') else {
        return Err("a namespace must be absolute (start with `/`)".into());
    };
    if rest.is_empty() {
        return Ok(());
    }
    if rest.ends_with('/') {
        return Err("a namespace must not end with `/`".into());
    }
    rest.split('/')
        .try_for_each(|t| check_token(t, "namespace"))
}

fn normalize_namespace(ns: &str) -> Result<String, ArgsError> {
    let abs = if ns.starts_with('/') {
        ns.to_string()
    } else {
        format!("/{ns}")
    };
    validate_abs_namespace(&abs).map_err(|reason| ArgsError::InvalidNamespace {
        namespace: ns.to_string(),
        reason,
    })?;
    Ok(abs)
}

/// A topic or service name as written in a remap rule (absolute, relative or private).
fn validate_topic_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("empty name".into());
    }
    if name.contains('*') {
        return Err(format!(
            "wildcards are not supported in remap rules (`{name}`)"
        ));
    }
    // Substitutions: only {node}, {ns}, {namespace}; replace them by a token for the checks.
    let mut plain = String::new();
    let mut rest = name;
    while let Some(open) = rest.find('{') {
        plain.push_str(&rest[..open]);
        let Some(close) = rest[open..].find('}') else {
            return Err(format!("unbalanced `{{` in `{name}`"));
        };
        let key = &rest[open + 1..open + close];
        if !matches!(key, "node" | "ns" | "namespace") {
            return Err(format!("unknown substitution `{{{key}}}` in `{name}`"));
        }
        plain.push('s');
        rest = &rest[open + close + 1..];
    }
    plain.push_str(rest);
    if plain.contains('}') {
        return Err(format!("unbalanced `}}` in `{name}`"));
    }
    let body = if let Some(r) = plain.strip_prefix('~') {
        if r.is_empty() {
            return Ok(());
        }
        r.strip_prefix('/')
            .ok_or_else(|| format!("`~` must be followed by `/` in `{name}`"))?
    } else {
        plain.strip_prefix('/').unwrap_or(&plain)
    };
    if body.ends_with('/') || body.is_empty() {
        return Err(format!("`{name}` must not end with `/`"));
    }
    body.split('/').try_for_each(|t| check_token(t, "name"))
}

fn split_scheme(from: &str) -> (Scheme, &str) {
    if let Some(r) = from.strip_prefix("rostopic://") {
        (Scheme::Topic, r)
    } else if let Some(r) = from.strip_prefix("rosservice://") {
        (Scheme::Service, r)
    } else {
        (Scheme::Any, from)
    }
}

fn parse_remap_rule(rule: &str) -> Result<RemapRule, ArgsError> {
    let err = |reason: String| ArgsError::InvalidRemapRule {
        rule: rule.to_string(),
        reason,
    };
    let (lhs, to) = rule
        .split_once(":=")
        .ok_or_else(|| err("missing `:=` between `from` and `to`".into()))?;
    if to.is_empty() {
        return Err(err("empty replacement after `:=`".into()));
    }
    // `node:from`, but not the `://` of a scheme.
    let (node, from) = match lhs.find(':') {
        Some(idx) if !lhs[idx..].starts_with("://") => {
            let node = &lhs[..idx];
            validate_node_name(node).map_err(|r| err(format!("node prefix: {r}")))?;
            (Some(node.to_string()), &lhs[idx + 1..])
        }
        _ => (None, lhs),
    };
    let (scheme, name) = split_scheme(from);
    let kind = match name {
        "__node" | "__name" | "__ns" if scheme != Scheme::Any => {
            return Err(err(format!(
                "`{name}` takes no rostopic:// or rosservice:// scheme"
            )));
        }
        "__node" | "__name" => {
            validate_node_name(to).map_err(|r| err(format!("new node name: {r}")))?;
            RuleKind::NodeName
        }
        "__ns" => {
            validate_abs_namespace(to).map_err(|r| err(format!("new namespace: {r}")))?;
            RuleKind::Namespace
        }
        _ => {
            validate_topic_name(name).map_err(|r| err(format!("`from`: {r}")))?;
            validate_topic_name(to).map_err(|r| err(format!("`to`: {r}")))?;
            RuleKind::Name {
                written_from: from.to_string(),
            }
        }
    };
    Ok(RemapRule {
        node,
        kind,
        to: to.to_string(),
    })
}

// ---------------------------------------------------------------------------------------------
// Parameter store: rcl's table of node-key entries
// ---------------------------------------------------------------------------------------------

/// Node-key entries in the order they were first created; within one entry, one value per
/// parameter name (a later assignment replaces the value in place), as rcl's `rcl_params_t`.
#[derive(Debug, Default)]
struct ParamStore {
    entries: Vec<(String, Vec<(String, Value)>)>,
}

impl ParamStore {
    fn set(&mut self, key: &str, name: String, value: Value) {
        let idx = match self.entries.iter().position(|(k, _)| k == key) {
            Some(idx) => idx,
            None => {
                self.entries.push((key.to_string(), Vec::new()));
                self.entries.len() - 1
            }
        };
        let params = &mut self.entries[idx].1;
        match params.iter_mut().find(|(n, _)| *n == name) {
            Some(slot) => slot.1 = value,
            None => params.push((name, value)),
        }
    }

    fn resolve(&self, fqn: &str) -> Vec<(String, Value)> {
        self.entries
            .iter()
            .filter(|(key, _)| node_key_matches(key, fqn))
            .flat_map(|(_, params)| params.iter().cloned())
            .collect()
    }
}

/// Does the parameter-file node key `key` (`/**`, `/**/node`, `/*/node`, `/ns/node`, `node`)
/// match the fully qualified node name `fqn`? As rclcpp: a leading `/` is added, then `*` is
/// one segment and `**` zero or more.
fn node_key_matches(key: &str, fqn: &str) -> bool {
    fn segs(s: &str) -> Vec<&str> {
        s.trim_start_matches('/').split('/').collect()
    }
    fn m(p: &[&str], s: &[&str]) -> bool {
        match p.split_first() {
            None => s.is_empty(),
            Some((&"**", rest)) => (0..=s.len()).any(|k| m(rest, &s[k..])),
            Some((&"*", rest)) => !s.is_empty() && m(rest, &s[1..]),
            Some((lit, rest)) => s.first() == Some(lit) && m(rest, &s[1..]),
        }
    }
    m(&segs(key), &segs(fqn))
}

/// A node key in a parameter file: segments of tokens, `*` or `**`.
fn validate_node_key(key: &str) -> Result<(), String> {
    let body = key.strip_prefix('/').unwrap_or(key);
    if body.is_empty() {
        return Err("empty node name".into());
    }
    if body.ends_with('/') {
        return Err("a node name must not end with `/`".into());
    }
    body.split('/').try_for_each(|seg| match seg {
        "*" | "**" => Ok(()),
        _ => check_token(seg, "node name"),
    })
}

fn validate_param_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("empty parameter name".into());
    }
    name.split('.').try_for_each(|seg| {
        if seg.is_empty() {
            Err(format!("parameter name `{name}` has an empty `.` segment"))
        } else if let Some(c) = seg
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
        {
            Err(format!("parameter name `{name}` has the character `{c}`"))
        } else {
            Ok(())
        }
    })
}

fn parse_param_rule(rule: &str, store: &mut ParamStore) -> Result<(), ArgsError> {
    let err = |reason: String| ArgsError::InvalidParamRule {
        rule: rule.to_string(),
        reason,
    };
    let (lhs, value) = rule
        .split_once(":=")
        .ok_or_else(|| err("missing `:=` between name and value".into()))?;
    let (key, name) = match lhs.split_once(':') {
        Some((node, name)) => {
            validate_node_name(node).map_err(|r| err(format!("node prefix: {r}")))?;
            (node, name)
        }
        None => ("/**", lhs),
    };
    validate_param_name(name).map_err(err)?;
    let value = parse_value_text(value).map_err(err)?;
    store.set(key, name.to_string(), value);
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// YAML: a small tree with line numbers, scalar styles and tags, from yaml-rust2's events
// ---------------------------------------------------------------------------------------------

#[derive(Debug)]
enum YNode {
    Scalar {
        text: String,
        style: TScalarStyle,
        tag: Option<Tag>,
        line: usize,
    },
    Seq {
        items: Vec<YNode>,
        line: usize,
    },
    Map {
        entries: Vec<(YNode, YNode)>,
        line: usize,
    },
    Alias {
        line: usize,
    },
}

impl YNode {
    fn line(&self) -> usize {
        match self {
            YNode::Scalar { line, .. }
            | YNode::Seq { line, .. }
            | YNode::Map { line, .. }
            | YNode::Alias { line } => *line,
        }
    }

    /// Short text for error messages.
    fn excerpt(&self) -> String {
        match self {
            YNode::Scalar { text, .. } => text.clone(),
            YNode::Seq { .. } => "[...]".into(),
            YNode::Map { .. } => "{...}".into(),
            YNode::Alias { .. } => "*alias".into(),
        }
    }
}

enum Partial {
    Seq(Vec<YNode>, usize),
    Map(Vec<(YNode, YNode)>, Option<YNode>, usize),
}

#[derive(Default)]
struct TreeBuilder {
    stack: Vec<Partial>,
    docs: Vec<YNode>,
}

impl TreeBuilder {
    fn push(&mut self, node: YNode) {
        match self.stack.last_mut() {
            None => self.docs.push(node),
            Some(Partial::Seq(items, _)) => items.push(node),
            Some(Partial::Map(entries, pending, _)) => match pending.take() {
                Some(key) => entries.push((key, node)),
                None => *pending = Some(node),
            },
        }
    }
}

impl MarkedEventReceiver for TreeBuilder {
    fn on_event(&mut self, ev: Event, mark: Marker) {
        let line = mark.line();
        match ev {
            Event::Scalar(text, style, _anchor, tag) => self.push(YNode::Scalar {
                text,
                style,
                tag,
                line,
            }),
            Event::SequenceStart(_, _) => self.stack.push(Partial::Seq(Vec::new(), line)),
            Event::MappingStart(_, _) => self.stack.push(Partial::Map(Vec::new(), None, line)),
            Event::SequenceEnd | Event::MappingEnd => {
                let node = match self.stack.pop() {
                    Some(Partial::Seq(items, line)) => YNode::Seq { items, line },
                    Some(Partial::Map(entries, _, line)) => YNode::Map { entries, line },
                    None => return,
                };
                self.push(node);
            }
            Event::Alias(_) => self.push(YNode::Alias { line }),
            _ => {}
        }
    }
}

/// Syntax error: (1-based line, message).
fn parse_yaml(text: &str) -> Result<Vec<YNode>, (usize, String)> {
    let mut builder = TreeBuilder::default();
    Parser::new_from_str(text)
        .load(&mut builder, true)
        .map_err(|e| (e.marker().line(), e.info().to_string()))?;
    Ok(builder.docs)
}

const TRUE_WORDS: [&str; 11] = [
    "Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON",
];
const FALSE_WORDS: [&str; 11] = [
    "N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF",
];

/// C's `strtoll(s, &end, 0)` accepting only when it consumes all of `s` without a range error.
fn c_strtoll(s: &str) -> Option<i64> {
    let (neg, body) = match s.as_bytes().first() {
        Some(b'-') => (true, &s[1..]),
        Some(b'+') => (false, &s[1..]),
        _ => (false, s),
    };
    let (radix, digits) = if body.len() > 2 && (body.starts_with("0x") || body.starts_with("0X")) {
        (16, &body[2..])
    } else if body.len() > 1 && body.starts_with('0') {
        (8, &body[1..])
    } else {
        (10, body)
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_digit(radix)) {
        return None;
    }
    let magnitude = i128::from_str_radix(digits, radix).ok()?;
    i64::try_from(if neg { -magnitude } else { magnitude }).ok()
}

/// C's `strtod` accepting only when it consumes all of `s` without a range error, plus
/// YAML's `.nan`/`.inf` spellings (as rcl).
fn c_strtod(s: &str) -> Option<f64> {
    match s {
        ".nan" | ".NaN" | ".NAN" => return Some(f64::NAN),
        ".inf" | ".Inf" | ".INF" | "+.inf" | "+.Inf" | "+.INF" => return Some(f64::INFINITY),
        "-.inf" | "-.Inf" | "-.INF" => return Some(f64::NEG_INFINITY),
        _ => {}
    }
    let v: f64 = s.parse().ok()?;
    let lower = s.to_ascii_lowercase();
    // strtod's ERANGE: overflow to infinity, or underflow to zero.
    if v.is_infinite() && !lower.contains("inf") {
        return None;
    }
    let mantissa = lower.split('e').next().unwrap_or("");
    if v == 0.0 && mantissa.chars().any(|c| ('1'..='9').contains(&c)) {
        return None;
    }
    Some(v)
}

fn is_str_tag(tag: &Option<Tag>) -> bool {
    tag.as_ref().is_some_and(|t| {
        t.suffix == "str" && (t.handle == "tag:yaml.org,2002:" || t.handle == "!!")
    })
}

/// rcl's typing of one YAML scalar.
fn scalar_value(text: &str, style: TScalarStyle, tag: &Option<Tag>) -> Result<Value, String> {
    if is_str_tag(tag) {
        return Ok(Value::String(text.to_string()));
    }
    let quoted = matches!(
        style,
        TScalarStyle::SingleQuoted | TScalarStyle::DoubleQuoted
    );
    if !quoted {
        if text.is_empty() {
            return Err("no value (write '' for an empty string)".into());
        }
        if TRUE_WORDS.contains(&text) {
            return Ok(Value::Boolean(true));
        }
        if FALSE_WORDS.contains(&text) {
            return Ok(Value::Boolean(false));
        }
        if let Some(i) = c_strtoll(text) {
            return Ok(Value::Integer(i));
        }
        if let Some(d) = c_strtod(text) {
            return Ok(Value::Double(d));
        }
    }
    Ok(Value::String(text.to_string()))
}

/// A value error: (line, offending text, reason).
type ValueError = (usize, String, String);

fn node_value(node: &YNode) -> Result<Value, ValueError> {
    match node {
        YNode::Scalar {
            text,
            style,
            tag,
            line,
        } => scalar_value(text, *style, tag).map_err(|r| (*line, text.clone(), r)),
        YNode::Seq { items, line } => seq_value(items, *line),
        YNode::Map { line, .. } => Err((
            *line,
            node.excerpt(),
            "expected a value, found a mapping".into(),
        )),
        YNode::Alias { line } => Err((
            *line,
            node.excerpt(),
            "YAML aliases are not supported".into(),
        )),
    }
}

fn seq_value(items: &[YNode], line: usize) -> Result<Value, ValueError> {
    if items.is_empty() {
        return Err((
            line,
            "[]".into(),
            "empty array: its element type can't be inferred".into(),
        ));
    }
    let mut array: Option<Value> = None;
    for item in items {
        if !matches!(item, YNode::Scalar { .. }) {
            return Err((
                item.line(),
                item.excerpt(),
                "array elements must be scalars (no nested arrays or mappings)".into(),
            ));
        }
        let value = node_value(item)?;
        match (&mut array, value) {
            (None, Value::Boolean(b)) => array = Some(Value::BooleanArray(vec![b])),
            (None, Value::Integer(x)) => array = Some(Value::IntegerArray(vec![x])),
            (None, Value::Double(x)) => array = Some(Value::DoubleArray(vec![x])),
            (None, Value::String(s)) => array = Some(Value::StringArray(vec![s])),
            (Some(Value::BooleanArray(a)), Value::Boolean(b)) => a.push(b),
            (Some(Value::IntegerArray(a)), Value::Integer(x)) => a.push(x),
            (Some(Value::DoubleArray(a)), Value::Double(x)) => a.push(x),
            (Some(Value::StringArray(a)), Value::String(s)) => a.push(s),
            (first, odd) => {
                let first = first
                    .as_ref()
                    .map_or("?", |a| type_name(a).trim_end_matches(" array"));
                return Err((
                    item.line(),
                    item.excerpt(),
                    format!(
                        "array mixes {first} and {} elements; ROS 2 arrays have one element \
                         type (write 0.0, not 0, in a double array)",
                        type_name(&odd)
                    ),
                ));
            }
        }
    }
    Ok(array.expect("non-empty array"))
}

/// The YAML value of a `-p name:=value` rule.
fn parse_value_text(text: &str) -> Result<Value, String> {
    let docs = parse_yaml(text).map_err(|(_, info)| format!("bad YAML value: {info}"))?;
    match docs.as_slice() {
        [] => Err("no value after `:=` (write '' for an empty string)".into()),
        [node] => node_value(node).map_err(|(_, _, reason)| reason),
        _ => Err("the value holds more than one YAML document".into()),
    }
}

// ---------------------------------------------------------------------------------------------
// Parameter files
// ---------------------------------------------------------------------------------------------

fn load_params_file(path: &Path, store: &mut ParamStore) -> Result<(), ArgsError> {
    let text = std::fs::read_to_string(path).map_err(|source| ArgsError::ParamFileRead {
        path: path.to_path_buf(),
        source,
    })?;
    let err = |line: usize, text: String, reason: String| ArgsError::ParamFile {
        path: path.to_path_buf(),
        line,
        text,
        reason,
    };
    let docs = parse_yaml(&text).map_err(|(line, info)| {
        let src = text
            .lines()
            .nth(line.saturating_sub(1))
            .unwrap_or("")
            .trim()
            .to_string();
        err(line, src, format!("YAML syntax error: {info}"))
    })?;
    let root = match docs.as_slice() {
        [] => return Ok(()),
        [root] => root,
        [_, second, ..] => {
            return Err(err(
                second.line(),
                second.excerpt(),
                "more than one YAML document".into(),
            ));
        }
    };
    let YNode::Map { entries, .. } = root else {
        return Err(err(
            root.line(),
            root.excerpt(),
            "the top level must be a mapping of node names".into(),
        ));
    };
    walk_node_keys(entries, "", store).map_err(|(line, text, reason)| err(line, text, reason))
}

fn key_text(key: &YNode) -> Result<&str, ValueError> {
    match key {
        YNode::Scalar { text, .. } if !text.is_empty() => Ok(text),
        _ => Err((
            key.line(),
            key.excerpt(),
            "keys must be non-empty scalars".into(),
        )),
    }
}

fn walk_node_keys(
    entries: &[(YNode, YNode)],
    prefix: &str,
    store: &mut ParamStore,
) -> Result<(), ValueError> {
    for (k, v) in entries {
        let key = key_text(k)?;
        if key == PARAMS_KEY {
            if prefix.is_empty() {
                return Err((
                    k.line(),
                    key.into(),
                    format!("`{PARAMS_KEY}` must be under a node name"),
                ));
            }
            validate_node_key(prefix).map_err(|r| (k.line(), prefix.to_string(), r))?;
            match v {
                YNode::Map { entries, .. } => flatten_params(entries, "", prefix, store)?,
                _ => {
                    return Err((
                        v.line(),
                        v.excerpt(),
                        format!("`{PARAMS_KEY}` must hold a mapping"),
                    ));
                }
            }
        } else {
            let node_key = if prefix.is_empty() {
                key.to_string()
            } else {
                format!("{prefix}/{key}")
            };
            match v {
                YNode::Map { entries, .. } => walk_node_keys(entries, &node_key, store)?,
                _ => {
                    return Err((
                        k.line(),
                        key.into(),
                        format!(
                            "expected a mapping under node name `{node_key}` (with a `{PARAMS_KEY}:` key)"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

fn flatten_params(
    entries: &[(YNode, YNode)],
    prefix: &str,
    node_key: &str,
    store: &mut ParamStore,
) -> Result<(), ValueError> {
    for (k, v) in entries {
        let key = key_text(k)?;
        let name = if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        };
        validate_param_name(&name).map_err(|r| (k.line(), key.to_string(), r))?;
        match v {
            YNode::Map { entries, .. } => flatten_params(entries, &name, node_key, store)?,
            _ => store.set(node_key, name, node_value(v)?),
        }
    }
    Ok(())
}
