//! Declared parameters with full descriptors (`rcl_interfaces/msg/ParameterDescriptor`):
//! the declarations, the [`declare_parameters!`](crate::declare_parameters) table, the rules
//! of a set and the [`ParameterStore`] of current values, with the one parameter value type,
//! [`Value`] (`rcl_interfaces/msg/ParameterValue` as an enum). Also the parameter-file
//! forms of a declaration table ([`params_yaml`], [`check_params_file`], [`markdown_table`]).
//!
//! Pure code: no DDS. `ros_node::params` serves a store over the six `rcl_interfaces`
//! parameter services and publishes `/parameter_events`, converting [`Value`] to and from
//! ros2-client's `ParameterValue` at that boundary only.
//!
//! Rules of a run-time set, checked in this order before the node's own validator
//! (each rejection names the parameter and the offending value; a rejection changes
//! nothing):
//! 1. the name is declared (`parameter 'x' is not declared`);
//! 2. the parameter is not read-only (`parameter 'rate_hz' is read-only (set at start-up
//!    only)`); read-only parameters take their value from the declaration or the start-up
//!    overrides;
//! 3. the value has the declared type: no dynamic typing, so a parameter can be neither
//!    retyped nor undeclared (set to `NOT_SET`);
//! 4. the value lies within the declared range (as rclcpp's
//!    `__check_parameter_value_in_range`: bounds inclusive with a 100-ulp tolerance for
//!    doubles, value on the `step` grid counted from `from` unless `step` is 0; unlike
//!    rclcpp, ranges also bind every element of integer and double arrays, and reject
//!    ±inf and NaN, which rclcpp's tolerance test lets through);
//! 5. the [`Validator`] accepts it.
//!
//! Accepted changes reach the node's own logic through the receiver returned by
//! `ros_node::params::ParameterServer::new`; the current values are always in the shared
//! [`ParameterStore`].

use std::collections::BTreeMap;
use std::fmt;
use std::sync::{Mutex, MutexGuard, PoisonError};

use msgs::rcl_interfaces::parameter_type;

/// A parameter value, `rcl_interfaces/msg/ParameterValue` as an enum: the value type of
/// every parameter, of the command line and parameter files ([`crate::args`]) and of the
/// store. The variants are ros2-client's (`ros2_client::ParameterValue`), so that
/// `ros_node::params` converts one to the other variant by variant at the DDS boundary.
#[derive(Debug, Clone, PartialEq, PartialOrd)]
pub enum Value {
    /// `NOT_SET`: no value (an unknown name's answer; never a declared parameter's value).
    NotSet,
    /// `bool`.
    Boolean(bool),
    /// `int64`.
    Integer(i64),
    /// `float64`.
    Double(f64),
    /// `string`.
    String(String),
    /// `byte[]`. No parameter-file or `-p` syntax produces it; it exists for values set from
    /// code and received over the parameter services.
    ByteArray(Vec<u8>),
    /// `bool[]`.
    BooleanArray(Vec<bool>),
    /// `int64[]`.
    IntegerArray(Vec<i64>),
    /// `float64[]`.
    DoubleArray(Vec<f64>),
    /// `string[]`.
    StringArray(Vec<String>),
}

/// A parameter's type, as `rcl_interfaces/msg/ParameterType` without `NOT_SET` (a declared
/// parameter always has a value).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ParamType {
    /// `bool`.
    Bool,
    /// `int64`.
    Integer,
    /// `float64`.
    Double,
    /// `string`.
    String,
    /// `byte[]`.
    ByteArray,
    /// `bool[]`.
    BoolArray,
    /// `int64[]`.
    IntegerArray,
    /// `float64[]`.
    DoubleArray,
    /// `string[]`.
    StringArray,
}

impl ParamType {
    /// The type of `value`; `None` for `NotSet`.
    pub fn of(value: &Value) -> Option<Self> {
        Some(match value {
            Value::NotSet => return None,
            Value::Boolean(_) => Self::Bool,
            Value::Integer(_) => Self::Integer,
            Value::Double(_) => Self::Double,
            Value::String(_) => Self::String,
            Value::ByteArray(_) => Self::ByteArray,
            Value::BooleanArray(_) => Self::BoolArray,
            Value::IntegerArray(_) => Self::IntegerArray,
            Value::DoubleArray(_) => Self::DoubleArray,
            Value::StringArray(_) => Self::StringArray,
        })
    }

    /// The `rcl_interfaces/msg/ParameterType` constant.
    pub fn wire(self) -> u8 {
        match self {
            Self::Bool => parameter_type::BOOL,
            Self::Integer => parameter_type::INTEGER,
            Self::Double => parameter_type::DOUBLE,
            Self::String => parameter_type::STRING,
            Self::ByteArray => parameter_type::BYTE_ARRAY,
            Self::BoolArray => parameter_type::BOOL_ARRAY,
            Self::IntegerArray => parameter_type::INTEGER_ARRAY,
            Self::DoubleArray => parameter_type::DOUBLE_ARRAY,
            Self::StringArray => parameter_type::STRING_ARRAY,
        }
    }

    /// rclcpp's name of the type (`rclcpp::to_string(ParameterType)`), e.g. `"double"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bool => "bool",
            Self::Integer => "integer",
            Self::Double => "double",
            Self::String => "string",
            Self::ByteArray => "byte_array",
            Self::BoolArray => "bool_array",
            Self::IntegerArray => "integer_array",
            Self::DoubleArray => "double_array",
            Self::StringArray => "string_array",
        }
    }
}

impl fmt::Display for ParamType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// rclcpp's name of the type of `value`, `"not set"` for `NotSet`.
fn type_name(value: &Value) -> &'static str {
    ParamType::of(value).map_or("not set", ParamType::name)
}

/// A [`Value`] in the form `ros2 param get` prints it: `true`, `5`, `0.5`, `space`,
/// `[a, b]`. Doubles always carry a decimal point (`5.0`), so a value's type shows.
#[derive(Clone, Copy, Debug)]
pub struct DisplayValue<'a>(pub &'a Value);

impl fmt::Display for DisplayValue<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fn list<T>(
            f: &mut fmt::Formatter<'_>,
            items: &[T],
            one: impl Fn(&mut fmt::Formatter<'_>, &T) -> fmt::Result,
        ) -> fmt::Result {
            f.write_str("[")?;
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    f.write_str(", ")?;
                }
                one(f, item)?;
            }
            f.write_str("]")
        }
        match self.0 {
            Value::NotSet => f.write_str("(not set)"),
            Value::Boolean(b) => write!(f, "{b}"),
            Value::Integer(i) => write!(f, "{i}"),
            Value::Double(d) => write!(f, "{d:?}"),
            Value::String(s) => f.write_str(s),
            Value::ByteArray(a) => list(f, a, |f, b| write!(f, "{b}")),
            Value::BooleanArray(a) => list(f, a, |f, b| write!(f, "{b}")),
            Value::IntegerArray(a) => list(f, a, |f, i| write!(f, "{i}")),
            Value::DoubleArray(a) => list(f, a, |f, d| write!(f, "{d:?}")),
            Value::StringArray(a) => list(f, a, |f, s| f.write_str(s)),
        }
    }
}

/// Allowed values of a `double` (or each element of a `double_array`) parameter:
/// `from ≤ v ≤ to`, and if `step > 0`, `v = from + k·step` for an integer `k` (or `v = to`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloatRange {
    /// Lower bound, inclusive.
    pub from: f64,
    /// Upper bound, inclusive; `≥ from`.
    pub to: f64,
    /// Grid spacing from `from`; 0 for any value in the interval.
    pub step: f64,
}

/// Allowed values of an `integer` (or each element of an `integer_array`) parameter:
/// `from ≤ v ≤ to`, and if `step > 0`, `(v − from) mod step = 0` (or `v = to`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IntRange {
    /// Lower bound, inclusive.
    pub from: i64,
    /// Upper bound, inclusive; `≥ from`.
    pub to: i64,
    /// Grid spacing from `from`; 0 for any value in the interval. At most `i64::MAX`.
    pub step: u64,
}

/// What `ros2 param describe` shows of a parameter (`rcl_interfaces/msg/ParameterDescriptor`;
/// `dynamic_typing` is always false: a parameter keeps its declared type).
#[derive(Clone, Debug, PartialEq)]
pub struct ParamDescriptor {
    /// Parameter name, e.g. `"gain"` or `"controller.gain"` (`.` separates namespaces).
    pub name: String,
    /// Declared type; every value must have it.
    pub param_type: ParamType,
    /// What the parameter means, with its unit.
    pub description: String,
    /// True: the value is fixed at start-up (declaration default or override) and every
    /// run-time set is rejected.
    pub read_only: bool,
    /// Range of a `double` or `double_array` parameter.
    pub floating_point_range: Option<FloatRange>,
    /// Range of an `integer` or `integer_array` parameter.
    pub integer_range: Option<IntRange>,
    /// Constraints the validator enforces that the fields cannot express, in plain English
    /// (e.g. `"one of: ground, space"`).
    pub additional_constraints: String,
}

/// A parameter declaration: its descriptor and default value.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamDecl {
    /// Name, type, description, constraints.
    pub descriptor: ParamDescriptor,
    /// Value unless a start-up override gives another; of type `descriptor.param_type`.
    pub default: Value,
}

impl ParamDecl {
    /// A writable parameter without range, typed by its `default`.
    ///
    /// A `NotSet` default is kept as given and rejected by [`ParameterStore::new`] (and so
    /// by `ros_node::params::ParameterServer::new`): a declared parameter needs a typed
    /// value.
    pub fn new(name: &str, default: Value, description: &str) -> Self {
        ParamDecl {
            descriptor: ParamDescriptor {
                name: name.to_string(),
                param_type: ParamType::of(&default).unwrap_or(ParamType::String),
                description: description.to_string(),
                read_only: false,
                floating_point_range: None,
                integer_range: None,
                additional_constraints: String::new(),
            },
            default,
        }
    }

    /// Make it read-only (fixed at start-up).
    #[must_use]
    pub fn read_only(mut self) -> Self {
        self.descriptor.read_only = true;
        self
    }

    /// Restrict a `double` / `double_array` to `[from, to]` on a grid of `step` (0: none).
    #[must_use]
    pub fn float_range(mut self, from: f64, to: f64, step: f64) -> Self {
        self.descriptor.floating_point_range = Some(FloatRange { from, to, step });
        self
    }

    /// Restrict an `integer` / `integer_array` to `[from, to]` on a grid of `step` (0: none).
    #[must_use]
    pub fn integer_range(mut self, from: i64, to: i64, step: u64) -> Self {
        self.descriptor.integer_range = Some(IntRange { from, to, step });
        self
    }

    /// Describe constraints the validator enforces.
    #[must_use]
    pub fn constraints(mut self, text: &str) -> Self {
        self.descriptor.additional_constraints = text.to_string();
        self
    }
}

/// A Rust type that a parameter of one ROS 2 type reads into and writes from (the field
/// types of a [`declare_parameters!`](crate::declare_parameters) table).
pub trait ParamKind: Sized {
    /// The value a default of this type is declared with.
    fn to_value(&self) -> Value;
    /// The value of parameter `name` as this type; the error names the parameter and the
    /// type it must have (an integer is accepted for a double, as rclcpp does not).
    fn from_value(name: &str, value: Option<Value>) -> Result<Self, String>;
}

fn wrong_type(name: &str, what: &str, got: &Option<Value>) -> String {
    format!("parameter '{name}' must be {what}, got {got:?}")
}

impl ParamKind for f64 {
    fn to_value(&self) -> Value {
        Value::Double(*self)
    }
    fn from_value(name: &str, value: Option<Value>) -> Result<Self, String> {
        match value {
            Some(Value::Double(v)) => Ok(v),
            Some(Value::Integer(v)) => Ok(v as f64),
            other => Err(wrong_type(name, "a double", &other)),
        }
    }
}

impl ParamKind for i64 {
    fn to_value(&self) -> Value {
        Value::Integer(*self)
    }
    fn from_value(name: &str, value: Option<Value>) -> Result<Self, String> {
        match value {
            Some(Value::Integer(v)) => Ok(v),
            other => Err(wrong_type(name, "an integer", &other)),
        }
    }
}

impl ParamKind for bool {
    fn to_value(&self) -> Value {
        Value::Boolean(*self)
    }
    fn from_value(name: &str, value: Option<Value>) -> Result<Self, String> {
        match value {
            Some(Value::Boolean(v)) => Ok(v),
            other => Err(wrong_type(name, "a bool", &other)),
        }
    }
}

impl ParamKind for String {
    fn to_value(&self) -> Value {
        Value::String(self.clone())
    }
    fn from_value(name: &str, value: Option<Value>) -> Result<Self, String> {
        match value {
            Some(Value::String(v)) => Ok(v),
            other => Err(wrong_type(name, "a string", &other)),
        }
    }
}

impl ParamKind for Vec<f64> {
    fn to_value(&self) -> Value {
        Value::DoubleArray(self.clone())
    }
    fn from_value(name: &str, value: Option<Value>) -> Result<Self, String> {
        match value {
            Some(Value::DoubleArray(v)) => Ok(v),
            Some(Value::IntegerArray(v)) => Ok(v.into_iter().map(|x| x as f64).collect()),
            other => Err(wrong_type(name, "a double array", &other)),
        }
    }
}

impl ParamKind for Vec<i64> {
    fn to_value(&self) -> Value {
        Value::IntegerArray(self.clone())
    }
    fn from_value(name: &str, value: Option<Value>) -> Result<Self, String> {
        match value {
            Some(Value::IntegerArray(v)) => Ok(v),
            other => Err(wrong_type(name, "an integer array", &other)),
        }
    }
}

impl ParamKind for Vec<String> {
    fn to_value(&self) -> Value {
        Value::StringArray(self.clone())
    }
    fn from_value(name: &str, value: Option<Value>) -> Result<Self, String> {
        match value {
            Some(Value::StringArray(v)) => Ok(v),
            other => Err(wrong_type(name, "a string array", &other)),
        }
    }
}

/// A node's parameters, declared once: each row gives the field, its Rust type
/// ([`ParamKind`]), the parameter's name, its default (of the field's type), its
/// description, then any of [`ParamDecl`]'s modifiers (`.read_only()`, `.float_range(..)`,
/// `.integer_range(..)`, `.constraints(..)`), in the spirit of ros2_controllers'
/// `generate_parameter_library` YAML. It generates
///
/// - the struct `$Params` with one public field per row, the parameters' values as typed;
/// - `$Params::declarations()`: the declaration table (descriptions, ranges, read-only
///   flags; `ros2 param describe` shows them and [`markdown_table`] prints them);
/// - `$Params::read(get)`: every value from a lookup (the store, or the store with proposed
///   changes on top), each checked for its type, the error naming the parameter;
/// - `$Params::defaults()`: the declared defaults, typed;
/// - the module `$names` with one `&str` constant per row, named as the field, so that
///   code that needs a parameter's name (a test's override, a change handler) spells it
///   through the table.
///
/// ```
/// ros_conventions::declare_parameters! {
///     /// The example's parameters.
///     pub struct Params, mod names {
///         rate_hz: i64 = ("rate_hz", 1000, "Loop rate [Hz].").integer_range(1, 20_000, 0).read_only();
///         gain: f64 = ("controller.gain", 2.5, "Proportional gain.");
///     }
/// }
/// let decls = Params::declarations();
/// assert_eq!(decls[1].descriptor.name, names::gain);
/// assert!(decls[0].descriptor.read_only);
/// let p = Params::read(&|n: &str| decls.iter().find(|d| d.descriptor.name == n).map(|d| d.default.clone())).unwrap();
/// assert_eq!(p, Params::defaults());
/// assert_eq!(p.gain, 2.5);
/// ```
#[macro_export]
macro_rules! declare_parameters {
    (
        $(#[$meta:meta])*
        $vis:vis struct $Params:ident, mod $names:ident {
            $(
                $(#[$fmeta:meta])*
                $field:ident : $ty:ty = ($name:expr, $default:expr, $desc:expr $(,)?)
                    $( . $modifier:ident ( $($arg:expr),* ) )* ;
            )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        $vis struct $Params {
            $( $(#[$fmeta])* pub $field: $ty, )*
        }

        impl $Params {
            /// The declaration table, in declaration order.
            pub fn declarations() -> ::std::vec::Vec<$crate::params::ParamDecl> {
                ::std::vec![$(
                    $crate::params::ParamDecl::new(
                        $name,
                        $crate::params::ParamKind::to_value(&{ let v: $ty = $default; v }),
                        $desc,
                    ) $( . $modifier ( $($arg),* ) )*
                ),*]
            }

            /// Every parameter's value from `get` (by name), checked for its type.
            pub fn read(
                get: &dyn Fn(&str) -> ::std::option::Option<$crate::params::Value>,
            ) -> ::std::result::Result<Self, ::std::string::String> {
                ::std::result::Result::Ok(Self {
                    $( $field: $crate::params::ParamKind::from_value($name, get($name))?, )*
                })
            }

            /// The declared defaults.
            pub fn defaults() -> Self {
                Self { $( $field: $default, )* }
            }
        }

        /// The parameters' names, one constant per field of the table.
        #[allow(non_upper_case_globals, dead_code)]
        $vis mod $names {
            $( pub const $field: &str = $name; )*
        }
    };
}

/// The node's own check of proposed values, after the built-in ones (declared, writable,
/// type, range) have passed.
///
/// Called with the store (current values) and the proposed `(name, value)` pairs: one pair
/// per call for `set_parameters`, the whole request for `set_parameters_atomically`, and at
/// start-up every declared parameter with its start-up value (so defaults are checked too).
/// `Err(reason)` rejects them all; the reason reaches the client as
/// `SetParametersResult.reason`. It must not block: it runs inside the service loop.
pub type Validator =
    Box<dyn Fn(&ParameterStore, &[(String, Value)]) -> Result<(), String> + Send + Sync>;

/// A validator that accepts everything the built-in checks accept.
pub fn accept_all() -> Validator {
    Box::new(|_, _| Ok(()))
}

/// Errors of [`ParameterStore::new`] (and so of `ros_node::params::ParameterServer::new`).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Two declarations of one name.
    #[error("parameter '{name}' is declared twice")]
    DuplicateDeclaration {
        /// The name.
        name: String,
    },
    /// A declaration contradicts itself (default of another type or out of its range, a
    /// range on a type it cannot bind, an empty or inverted range).
    #[error("declaration of parameter '{name}' is invalid: {reason}")]
    InvalidDeclaration {
        /// The name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// A start-up override (command line, parameter file) or the start-up configuration as
    /// a whole was rejected: the node must not start.
    #[error("invalid start-up parameters: {reason}")]
    InvalidStartup {
        /// The rejection, as a run-time set would report it.
        reason: String,
    },
}

/// The answer to a `list_parameters` request (`rcl_interfaces/msg/ListParametersResult`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ListResult {
    /// The selected names, sorted.
    pub names: Vec<String>,
    /// The distinct namespaces (up to the last `.`) of the selected names.
    pub prefixes: Vec<String>,
}

/// Accepted changes, in the order applied: one `(name, value)` per parameter.
pub type Changes = Vec<(String, Value)>;

/// Declared parameters with their descriptors and current values. Shared (`Arc`) between
/// `ros_node::params::ParameterServer` (the only writer) and the node's logic (readers).
#[derive(Debug)]
pub struct ParameterStore {
    descriptors: BTreeMap<String, ParamDescriptor>,
    values: Mutex<BTreeMap<String, Value>>,
    /// Held for a whole check-and-apply, so that the validator sees the values it is
    /// judging against and two sets never interleave. Never held with `values` by a caller
    /// of the validator (the validator reads `values`).
    transaction: Mutex<()>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic elsewhere (e.g. in a validator) leaves the map consistent: every write is a
    // single insert.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl ParameterStore {
    /// The store after start-up: `decls` with their defaults, then `overrides` applied.
    ///
    /// Declarations are checked for consistency ([`Error::DuplicateDeclaration`],
    /// [`Error::InvalidDeclaration`]). Overrides are checked like a run-time set except
    /// that read-only parameters accept them (an unknown name, a wrong type or an
    /// out-of-range value is an [`Error::InvalidStartup`]); then `validator` sees every
    /// declared parameter with its start-up value. Of two overrides of one name the later
    /// wins.
    pub fn new(
        decls: Vec<ParamDecl>,
        overrides: Vec<(String, Value)>,
        validator: &Validator,
    ) -> Result<Self, Error> {
        let mut descriptors = BTreeMap::new();
        let mut values = BTreeMap::new();
        for ParamDecl {
            descriptor,
            default,
        } in decls
        {
            let name = descriptor.name.clone();
            check_declaration(&descriptor, &default).map_err(|reason| {
                Error::InvalidDeclaration {
                    name: name.clone(),
                    reason,
                }
            })?;
            if descriptors.insert(name.clone(), descriptor).is_some() {
                return Err(Error::DuplicateDeclaration { name });
            }
            values.insert(name, default);
        }
        let store = ParameterStore {
            descriptors,
            values: Mutex::new(values),
            transaction: Mutex::new(()),
        };

        for (name, value) in &overrides {
            store
                .check_builtin(name, value, Phase::Startup)
                .map_err(|reason| Error::InvalidStartup { reason })?;
        }
        let mut startup = store.values();
        for (name, value) in overrides {
            if let Some(slot) = startup.iter_mut().find(|(n, _)| *n == name) {
                slot.1 = value;
            }
        }
        validator(&store, &startup).map_err(|reason| Error::InvalidStartup { reason })?;
        *lock(&store.values) = startup.into_iter().collect();
        Ok(store)
    }

    /// Current value of `name`; `None` if not declared.
    pub fn get(&self, name: &str) -> Option<Value> {
        lock(&self.values).get(name).cloned()
    }

    /// The value `name` would have once `changes` (a proposed atomic set; a later entry
    /// for the same name wins) were applied: what a [`Validator`] checks against.
    pub fn get_after(&self, changes: &[(String, Value)], name: &str) -> Option<Value> {
        changes
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.clone())
            .or_else(|| self.get(name))
    }

    /// All `(name, value)` pairs, sorted by name.
    pub fn values(&self) -> Vec<(String, Value)> {
        lock(&self.values)
            .iter()
            .map(|(n, v)| (n.clone(), v.clone()))
            .collect()
    }

    /// Declared names, sorted.
    pub fn names(&self) -> Vec<String> {
        self.descriptors.keys().cloned().collect()
    }

    /// Descriptor of `name`; `None` if not declared.
    pub fn descriptor(&self, name: &str) -> Option<&ParamDescriptor> {
        self.descriptors.get(name)
    }

    /// The names a `list_parameters` request selects, as rclcpp (same logic as
    /// ros2-client's `ParameterStore::list`).
    ///
    /// With no `prefixes`, names with fewer than `depth` `.` separators (`depth` 0:
    /// unlimited). Otherwise names equal to a prefix or under `prefix.` within `depth`
    /// further levels. `prefixes` of the result: the distinct namespaces (up to the last
    /// `.`) of the listed names.
    pub fn list(&self, prefixes: &[String], depth: u64) -> ListResult {
        let within_depth = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
        let mut result = ListResult {
            names: vec![],
            prefixes: vec![],
        };
        for name in self.descriptors.keys() {
            let get_all = prefixes.is_empty() && within_depth(name);
            let prefix_matches = prefixes.iter().any(|prefix| {
                name == prefix
                    || name
                        .strip_prefix(prefix.as_str())
                        .and_then(|rest| rest.strip_prefix('.'))
                        .is_some_and(|rest| within_depth(&format!(".{rest}")))
            });
            if get_all || prefix_matches {
                result.names.push(name.clone());
                if let Some((namespace, _)) = name.rsplit_once('.')
                    && !result.prefixes.iter().any(|p| p == namespace)
                {
                    result.prefixes.push(namespace.to_string());
                }
            }
        }
        result
    }

    /// Would `set_parameters_atomically(params)` succeed now? Runs every check (built-in
    /// and `validator`) and changes nothing. For testing a node's validator without DDS.
    pub fn check_set(
        &self,
        params: &[(String, Value)],
        validator: &Validator,
    ) -> Result<(), String> {
        let _transaction = lock(&self.transaction);
        self.check_all(params, validator)
    }

    /// The built-in rules, in order: declared, writable (run time only), type, range.
    fn check_builtin(&self, name: &str, value: &Value, phase: Phase) -> Result<(), String> {
        let Some(d) = self.descriptors.get(name) else {
            return Err(format!("parameter '{name}' is not declared"));
        };
        if d.read_only && phase == Phase::Runtime {
            return Err(format!(
                "parameter '{name}' is read-only (set at start-up only)"
            ));
        }
        check_value(d, value)
    }

    fn check_all(&self, params: &[(String, Value)], validator: &Validator) -> Result<(), String> {
        for (name, value) in params {
            self.check_builtin(name, value, Phase::Runtime)?;
        }
        validator(self, params)
    }

    fn apply(&self, params: &[(String, Value)]) {
        let mut values = lock(&self.values);
        for (name, value) in params {
            values.insert(name.clone(), value.clone());
        }
    }

    /// `set_parameters`: each parameter checked and applied on its own, in order (a later
    /// one is judged against the values the earlier ones left). One result per parameter.
    pub fn set_each(
        &self,
        params: Vec<(String, Value)>,
        validator: &Validator,
    ) -> Vec<Result<(String, Value), String>> {
        let _transaction = lock(&self.transaction);
        params
            .into_iter()
            .map(|param| {
                let one = std::slice::from_ref(&param);
                self.check_all(one, validator)?;
                self.apply(one);
                Ok(param)
            })
            .collect()
    }

    /// `set_parameters_atomically`: all checked (built-in, then the validator with all of
    /// them), then all applied; or none on the first rejection.
    pub fn set_atomically(
        &self,
        params: Vec<(String, Value)>,
        validator: &Validator,
    ) -> Result<Changes, String> {
        let _transaction = lock(&self.transaction);
        self.check_all(&params, validator)?;
        self.apply(&params);
        Ok(params)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Start-up override: read-only parameters accept it.
    Startup,
    /// Service request.
    Runtime,
}

/// The declaration is self-consistent: typed default of the declared type, ranges only on
/// the types they bind and well-formed, default within them.
fn check_declaration(d: &ParamDescriptor, default: &Value) -> Result<(), String> {
    if d.name.is_empty() {
        return Err("the name is empty".to_string());
    }
    if let Some(r) = d.floating_point_range {
        if !matches!(d.param_type, ParamType::Double | ParamType::DoubleArray) {
            return Err(format!(
                "a floating-point range on a {} parameter",
                d.param_type
            ));
        }
        if !(r.from.is_finite() && r.to.is_finite() && r.from <= r.to) {
            return Err(format!(
                "floating-point range [{:?}, {:?}] is not a finite interval",
                r.from, r.to
            ));
        }
        if !(r.step.is_finite() && r.step >= 0.0) {
            return Err(format!("floating-point step {:?} is not ≥ 0", r.step));
        }
    }
    if let Some(r) = d.integer_range {
        if !matches!(d.param_type, ParamType::Integer | ParamType::IntegerArray) {
            return Err(format!("an integer range on a {} parameter", d.param_type));
        }
        if r.from > r.to {
            return Err(format!("integer range [{}, {}] is empty", r.from, r.to));
        }
        if i64::try_from(r.step).is_err() {
            return Err(format!("integer step {} exceeds i64::MAX", r.step));
        }
    }
    check_value(d, default).map_err(|reason| format!("default value: {reason}"))
}

/// Type and range of `value` against the descriptor.
fn check_value(d: &ParamDescriptor, value: &Value) -> Result<(), String> {
    let name = &d.name;
    if ParamType::of(value) != Some(d.param_type) {
        return Err(format!(
            "parameter '{name}' has type {}, got a value of type {}",
            d.param_type,
            type_name(value)
        ));
    }
    match (value, d.floating_point_range, d.integer_range) {
        (Value::Double(v), Some(r), _) => check_float(name, *v, r),
        (Value::DoubleArray(vs), Some(r), _) => {
            vs.iter().try_for_each(|v| check_float(name, *v, r))
        }
        (Value::Integer(v), _, Some(r)) => check_int(name, *v, r),
        (Value::IntegerArray(vs), _, Some(r)) => vs.iter().try_for_each(|v| check_int(name, *v, r)),
        _ => Ok(()),
    }
}

/// rclcpp's `__are_doubles_equal` (100 ulp relative).
fn doubles_equal(x: f64, y: f64) -> bool {
    (x - y).abs() <= f64::EPSILON * (x + y).abs() * 100.0
}

fn check_float(name: &str, v: f64, r: FloatRange) -> Result<(), String> {
    // Unlike rclcpp, whose tolerance test |v − bound| ≤ ε·|v + bound|·100 holds for an
    // infinite v, so that it accepts ±inf for any range.
    if !v.is_finite() {
        return Err(format!(
            "parameter '{name}' = {v:?} is outside the range [{:?}, {:?}]",
            r.from, r.to
        ));
    }
    if doubles_equal(v, r.from) || doubles_equal(v, r.to) {
        return Ok(());
    }
    // Written so that NaN is outside.
    if !(v >= r.from && v <= r.to) {
        return Err(format!(
            "parameter '{name}' = {v:?} is outside the range [{:?}, {:?}]",
            r.from, r.to
        ));
    }
    if r.step == 0.0 {
        return Ok(());
    }
    let k = ((v - r.from) / r.step).round();
    if doubles_equal(v, r.from + k * r.step) {
        Ok(())
    } else {
        Err(format!(
            "parameter '{name}' = {v:?} is not on the grid {:?} + k·{:?} of the range [{:?}, {:?}]",
            r.from, r.step, r.from, r.to
        ))
    }
}

fn check_int(name: &str, v: i64, r: IntRange) -> Result<(), String> {
    if v < r.from || v > r.to {
        return Err(format!(
            "parameter '{name}' = {v} is outside the range [{}, {}]",
            r.from, r.to
        ));
    }
    if r.step == 0 || v == r.to || (i128::from(v) - i128::from(r.from)) % i128::from(r.step) == 0 {
        Ok(())
    } else {
        Err(format!(
            "parameter '{name}' = {v} is not on the grid {} + k·{} of the range [{}, {}]",
            r.from, r.step, r.from, r.to
        ))
    }
}

/// A ROS 2 parameter file (`--params-file` format) for node `node` with every declared
/// parameter at its default, nested by the `.` in the names, each preceded by its
/// description (and "read-only" where it is) as a comment. Each node prints its own with
/// `--parameters-yaml`; `launch_scripts/params/*.yaml` are this output. Names that share a
/// prefix must be declared next to each other (they are in one YAML mapping).
pub fn params_yaml(node: &str, decls: &[ParamDecl]) -> String {
    use std::fmt::Write as _;
    let mut out = format!(
        "# Parameters of the {node} node at their defaults (ROS 2 parameter-file format),\n\
         # generated by `{node} --parameters-yaml` from the node's declaration table.\n\
         {node}:\n  ros__parameters:\n"
    );
    let mut open: Vec<&str> = Vec::new();
    for d in decls {
        let p = &d.descriptor;
        let parts: Vec<&str> = p.name.split('.').collect();
        let (groups, leaf) = parts.split_at(parts.len() - 1);
        let common = open.iter().zip(groups).take_while(|(a, b)| a == b).count();
        open.truncate(common);
        for g in &groups[common..] {
            let _ = writeln!(out, "{}{g}:", "  ".repeat(2 + open.len()));
            open.push(g);
        }
        let indent = "  ".repeat(2 + open.len());
        let ro = if p.read_only { " (read-only)" } else { "" };
        for line in wrap(&format!("{}{ro}", p.description), 88 - indent.len() - 2) {
            let _ = writeln!(out, "{indent}# {line}");
        }
        let _ = writeln!(out, "{indent}{}: {}", leaf[0], yaml_value(&d.default));
    }
    out
}

/// Words of `text` in lines of at most `width` characters (a longer word stands alone).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let line = lines.last_mut().expect("one line");
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            lines.push(word.to_string());
        } else {
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(word);
        }
    }
    lines
}

/// A value in YAML flow style, typed as the parameter is: doubles always with a `.` or an
/// exponent (`200.0`, not `200`, which would be an integer), strings quoted.
fn yaml_value(v: &Value) -> String {
    fn double(d: f64) -> String {
        format!("{d:?}")
    }
    fn string(s: &str) -> String {
        format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
    }
    fn list<T>(a: &[T], f: impl Fn(&T) -> String) -> String {
        format!("[{}]", a.iter().map(f).collect::<Vec<_>>().join(", "))
    }
    match v {
        Value::NotSet => "~".into(),
        Value::Boolean(b) => b.to_string(),
        Value::Integer(i) => i.to_string(),
        Value::Double(d) => double(*d),
        Value::String(s) => string(s),
        Value::ByteArray(a) => list(a, |b| b.to_string()),
        Value::BooleanArray(a) => list(a, |b| b.to_string()),
        Value::IntegerArray(a) => list(a, |i| i.to_string()),
        Value::DoubleArray(a) => list(a, |d| double(*d)),
        Value::StringArray(a) => list(a, |s| string(s)),
    }
}

/// The parameters that a `--params-file` at `path` gives node `node` (as the node's command
/// line would read it), or why it cannot be read. For checking a parameter file against a
/// declaration table.
pub fn read_params_file(
    node: &str,
    path: &std::path::Path,
) -> Result<Vec<(String, Value)>, String> {
    let argv = [
        node.to_string(),
        "--ros-args".into(),
        "--params-file".into(),
        path.display().to_string(),
    ];
    let args = crate::args::RosArgs::parse(&argv, node, "/").map_err(|e| e.to_string())?;
    Ok(args.params)
}

/// Checks that the parameter file at `path` is [`params_yaml`]'s output for `node` and
/// `decls`, and that the node's command line reads it back as exactly every declared
/// default; the error says which part failed and how to regenerate the file.
pub fn check_params_file(
    node: &str,
    decls: &[ParamDecl],
    path: &std::path::Path,
) -> Result<(), String> {
    let shipped = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if shipped != params_yaml(node, decls) {
        return Err(format!(
            "{} is stale: write `{node} --parameters-yaml` into it",
            path.display()
        ));
    }
    let read = read_params_file(node, path)?;
    for d in decls {
        let got = read.iter().find(|(name, _)| *name == d.descriptor.name);
        if got.map(|(_, v)| v) != Some(&d.default) {
            return Err(format!(
                "{}: {} reads back as {got:?}, declared {:?}",
                path.display(),
                d.descriptor.name,
                d.default
            ));
        }
    }
    if read.len() != decls.len() {
        return Err(format!(
            "{}: {} values for {} parameters",
            path.display(),
            read.len(),
            decls.len()
        ));
    }
    Ok(())
}

/// A Markdown table of declarations (name, type, default, range or constraint, run-time
/// settable, description), as the README's "ROS 2 interface" section shows them. Each
/// node prints its own with `--parameters-markdown`.
pub fn markdown_table(decls: &[ParamDecl]) -> String {
    let mut out = String::from(
        "| parameter | type | default | range / values | set at run time | description |\n|---|---|---|---|---|---|\n",
    );
    for d in decls {
        let p = &d.descriptor;
        let mut range = String::new();
        if let Some(r) = p.floating_point_range {
            range = format!("[{}, {}]", r.from, r.to);
        }
        if let Some(r) = p.integer_range {
            range = format!("[{}, {}]", r.from, r.to);
        }
        if !p.additional_constraints.is_empty() {
            if !range.is_empty() {
                range.push_str("; ");
            }
            range.push_str(&p.additional_constraints);
        }
        out.push_str(&format!(
            "| `{}` | {} | `{}` | {} | {} | {} |\n",
            p.name,
            p.param_type.name(),
            DisplayValue(&d.default),
            if range.is_empty() {
                "—".into()
            } else {
                range
            },
            if p.read_only {
                "no (start-up only)"
            } else {
                "yes"
            },
            p.description.replace('|', "\\|"),
        ));
    }
    out
}

#[cfg(test)]
mod yaml_tests {
    use super::*;

    /// A generated parameter file, read back as a node's command line reads it, gives every
    /// declared parameter its default with its type: doubles that print as integers stay
    /// doubles, strings with quotes and backslashes survive, `a.b.c` names nest and
    /// un-nest, an empty string and empty arrays stay themselves.
    #[test]
    fn a_generated_params_file_reads_back_as_every_default_with_its_type() {
        let decls = vec![
            ParamDecl::new("rate_hz", Value::Integer(1000), "Rate [Hz].").read_only(),
            ParamDecl::new(
                "limit",
                Value::DoubleArray(vec![200.0, 1e-9]),
                "Limit | a pipe.",
            ),
            ParamDecl::new("gain", Value::Double(5.0), "A double that prints as 5."),
            ParamDecl::new(
                "a.b.c",
                Value::String("say \"hi\" \\ there: #1".into()),
                "Nested.",
            ),
            ParamDecl::new("a.b.d", Value::Boolean(true), "Nested too."),
            ParamDecl::new("a.e", Value::String(String::new()), "Empty."),
            ParamDecl::new(
                "names",
                Value::StringArray(vec!["j1".into(), "x y".into()]),
                "Names.",
            ),
            ParamDecl::new("idx", Value::IntegerArray(vec![0, -3]), "Integers."),
            ParamDecl::new("top", Value::Double(-0.25), &"long words ".repeat(30)),
        ];
        let text = params_yaml("some_node", &decls);
        let dir = std::env::temp_dir().join(format!("ros_node_yaml_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.yaml");
        std::fs::write(&path, &text).unwrap();
        check_params_file("some_node", &decls, &path).unwrap();
        // And it fails on a file that is not the generated one.
        std::fs::write(&path, text.replace("gain: 5.0", "gain: 5.5")).unwrap();
        let stale = check_params_file("some_node", &decls, &path).unwrap_err();
        assert!(stale.contains("stale"), "{stale}");
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(text.lines().all(|l| l.len() <= 88), "{text}");
    }
}

#[cfg(test)]
mod tests {
    //! The validation rules without DDS: each test states the rule it checks.

    use super::*;

    fn decls() -> Vec<ParamDecl> {
        vec![
            ParamDecl::new(
                "gravity_mode",
                Value::String("ground".into()),
                "gravity model",
            )
            .constraints("one of: ground, space"),
            ParamDecl::new("gain", Value::Double(10.0), "gain").float_range(0.0, 1000.0, 0.0),
            ParamDecl::new("rate_hz", Value::Integer(100), "loop rate, Hz")
                .integer_range(1, 1000, 0)
                .read_only(),
            ParamDecl::new(
                "joints",
                Value::StringArray(vec!["j1".into(), "j2".into()]),
                "joint names",
            )
            .read_only(),
            ParamDecl::new("enabled", Value::Boolean(true), "on/off"),
            ParamDecl::new("step", Value::Integer(0), "grid").integer_range(0, 10, 5),
            ParamDecl::new("fstep", Value::Double(0.0), "grid").float_range(0.0, 1.0, 0.25),
            ParamDecl::new("limits", Value::DoubleArray(vec![1.0]), "limits")
                .float_range(0.0, 2.0, 0.0),
            ParamDecl::new("a.b", Value::Integer(0), "nested"),
            ParamDecl::new("a.b.c", Value::Integer(0), "nested"),
        ]
    }

    fn gravity_validator() -> Validator {
        Box::new(|_store, params| {
            for (name, value) in params {
                if name == "gravity_mode"
                    && !matches!(value, Value::String(s) if s == "ground" || s == "space")
                {
                    return Err(format!(
                        "gravity_mode must be one of: ground, space (got '{}')",
                        DisplayValue(value)
                    ));
                }
            }
            Ok(())
        })
    }

    fn store() -> ParameterStore {
        ParameterStore::new(decls(), vec![], &gravity_validator()).unwrap()
    }

    fn p(name: &str, value: Value) -> (String, Value) {
        (name.to_string(), value)
    }

    fn d(v: f64) -> Value {
        Value::Double(v)
    }

    fn s(v: &str) -> Value {
        Value::String(v.to_string())
    }

    /// One set through `set_each`; returns the result.
    fn set1(st: &ParameterStore, name: &str, value: Value) -> Result<(), String> {
        st.set_each(vec![p(name, value)], &gravity_validator())
            .pop()
            .unwrap()
            .map(|_| ())
    }

    #[test]
    fn defaults_are_the_start_values() {
        let st = store();
        assert_eq!(st.get("gain"), Some(d(10.0)));
        assert_eq!(st.get("gravity_mode"), Some(s("ground")));
        assert_eq!(st.get("nope"), None);
        assert_eq!(st.names().len(), 10);
    }

    #[test]
    fn unknown_name_is_rejected_and_named() {
        let st = store();
        assert_eq!(
            set1(&st, "x", d(1.0)).unwrap_err(),
            "parameter 'x' is not declared"
        );
    }

    #[test]
    fn wrong_type_is_rejected_with_both_types() {
        let st = store();
        let e = set1(&st, "gain", s("high")).unwrap_err();
        assert!(
            e.contains("'gain'") && e.contains("double") && e.contains("string"),
            "{e}"
        );
        // Integer for a double is a wrong type too (as rclcpp: no coercion).
        let e = set1(&st, "gain", Value::Integer(5)).unwrap_err();
        assert!(e.contains("integer"), "{e}");
        // A declared parameter cannot be undeclared.
        let e = set1(&st, "gain", Value::NotSet).unwrap_err();
        assert!(e.contains("not set"), "{e}");
        assert_eq!(st.get("gain"), Some(d(10.0)));
    }

    #[test]
    fn read_only_is_rejected_at_run_time_only() {
        let st = store();
        assert_eq!(
            set1(&st, "rate_hz", Value::Integer(50)).unwrap_err(),
            "parameter 'rate_hz' is read-only (set at start-up only)"
        );
        // Read-only comes before the type check: the reason is the useful one.
        assert!(
            set1(&st, "joints", s("j1"))
                .unwrap_err()
                .contains("read-only")
        );
        assert_eq!(st.get("rate_hz"), Some(Value::Integer(100)));
        // At start-up an override of a read-only parameter is fine.
        let st = ParameterStore::new(
            decls(),
            vec![p("rate_hz", Value::Integer(250))],
            &gravity_validator(),
        )
        .unwrap();
        assert_eq!(st.get("rate_hz"), Some(Value::Integer(250)));
    }

    #[test]
    fn float_range_bounds_are_inclusive_and_name_the_range() {
        let st = store();
        let e = set1(&st, "gain", d(-5.0)).unwrap_err();
        assert_eq!(
            e,
            "parameter 'gain' = -5.0 is outside the range [0.0, 1000.0]"
        );
        assert!(set1(&st, "gain", d(1000.0 + 1e-9)).is_err());
        assert!(set1(&st, "gain", d(f64::NAN)).is_err());
        assert!(set1(&st, "gain", d(f64::INFINITY)).is_err());
        assert_eq!(st.get("gain"), Some(d(10.0)));
        assert!(set1(&st, "gain", d(0.0)).is_ok());
        assert!(set1(&st, "gain", d(1000.0)).is_ok());
        // Within rclcpp's 100-ulp tolerance of a bound.
        assert!(set1(&st, "gain", d(1000.0 * (1.0 + 10.0 * f64::EPSILON))).is_ok());
    }

    #[test]
    fn float_step_grid() {
        let st = store();
        assert!(set1(&st, "fstep", d(0.75)).is_ok());
        assert!(set1(&st, "fstep", d(0.1 + 0.15)).is_ok()); // 0.25 with rounding error
        let e = set1(&st, "fstep", d(0.3)).unwrap_err();
        assert!(e.contains("grid"), "{e}");
    }

    #[test]
    fn integer_range_and_step() {
        let st = store();
        assert!(set1(&st, "step", Value::Integer(5)).is_ok());
        assert!(set1(&st, "step", Value::Integer(10)).is_ok());
        let e = set1(&st, "step", Value::Integer(3)).unwrap_err();
        assert!(e.contains("grid"), "{e}");
        let e = set1(&st, "step", Value::Integer(11)).unwrap_err();
        assert_eq!(e, "parameter 'step' = 11 is outside the range [0, 10]");
        assert_eq!(st.get("step"), Some(Value::Integer(10)));
    }

    #[test]
    fn ranges_bind_array_elements() {
        let st = store();
        assert!(set1(&st, "limits", Value::DoubleArray(vec![0.5, 2.0])).is_ok());
        let e = set1(&st, "limits", Value::DoubleArray(vec![0.5, 3.0])).unwrap_err();
        assert!(e.contains("3.0"), "{e}");
    }

    #[test]
    fn validator_runs_after_builtin_checks_and_its_reason_is_kept() {
        let st = store();
        let e = set1(&st, "gravity_mode", s("moon")).unwrap_err();
        assert_eq!(e, "gravity_mode must be one of: ground, space (got 'moon')");
        assert!(set1(&st, "gravity_mode", s("space")).is_ok());
        assert_eq!(st.get("gravity_mode"), Some(s("space")));
    }

    #[test]
    fn set_parameters_is_per_parameter() {
        let st = store();
        let results = st.set_each(
            vec![
                p("gain", d(5.0)),
                p("gain", d(-1.0)),
                p("enabled", Value::Boolean(false)),
                p("rate_hz", Value::Integer(1)),
            ],
            &gravity_validator(),
        );
        let ok: Vec<bool> = results.iter().map(Result::is_ok).collect();
        assert_eq!(ok, [true, false, true, false]);
        assert_eq!(st.get("gain"), Some(d(5.0)));
        assert_eq!(st.get("enabled"), Some(Value::Boolean(false)));
    }

    #[test]
    fn set_atomically_is_all_or_nothing() {
        let st = store();
        let e = st
            .set_atomically(
                vec![p("gain", d(20.0)), p("gravity_mode", s("moon"))],
                &gravity_validator(),
            )
            .unwrap_err();
        assert!(e.contains("moon"), "{e}");
        assert_eq!(st.get("gain"), Some(d(10.0)));
        // A built-in rejection of the last one also blocks the first.
        assert!(
            st.set_atomically(
                vec![p("gain", d(20.0)), p("rate_hz", Value::Integer(5))],
                &gravity_validator(),
            )
            .is_err()
        );
        assert_eq!(st.get("gain"), Some(d(10.0)));
        let changes = st
            .set_atomically(
                vec![p("gain", d(20.0)), p("gravity_mode", s("space"))],
                &gravity_validator(),
            )
            .unwrap();
        assert_eq!(changes.len(), 2);
        assert_eq!(st.get("gain"), Some(d(20.0)));
        assert_eq!(st.get("gravity_mode"), Some(s("space")));
    }

    #[test]
    fn validator_sees_the_whole_atomic_request_and_current_values() {
        // Cross-parameter rule: gain > 100 only in space.
        let v: Validator = Box::new(|store, params| {
            let after = |name: &str| store.get_after(params, name);
            match (after("gain"), after("gravity_mode")) {
                (Some(Value::Double(g)), Some(Value::String(m))) if g > 100.0 && m != "space" => {
                    Err("gain > 100 needs gravity_mode space".to_string())
                }
                _ => Ok(()),
            }
        });
        let st = ParameterStore::new(decls(), vec![], &v).unwrap();
        assert!(st.set_atomically(vec![p("gain", d(200.0))], &v).is_err());
        assert!(
            st.set_atomically(vec![p("gain", d(200.0)), p("gravity_mode", s("space"))], &v)
                .is_ok()
        );
        assert_eq!(
            st.check_set(&[p("gravity_mode", s("ground"))], &v)
                .unwrap_err(),
            "gain > 100 needs gravity_mode space"
        );
        // check_set changed nothing.
        assert_eq!(st.get("gravity_mode"), Some(s("space")));
    }

    #[test]
    fn bad_startup_overrides_refuse_to_start() {
        let cases = [
            (p("gain", d(-5.0)), "outside the range [0.0, 1000.0]"),
            (p("gain", Value::Integer(5)), "type"),
            (p("gravity_mode", s("moon")), "gravity_mode must be one of"),
            (p("nope", d(1.0)), "parameter 'nope' is not declared"),
            (
                p("rate_hz", Value::Integer(0)),
                "outside the range [1, 1000]",
            ),
        ];
        for (ov, want) in cases {
            let e =
                ParameterStore::new(decls(), vec![ov.clone()], &gravity_validator()).unwrap_err();
            assert!(matches!(e, Error::InvalidStartup { .. }), "{ov:?}: {e}");
            let text = e.to_string();
            assert!(text.contains(want), "{ov:?}: {text}");
        }
        // The later of two overrides wins.
        let st = ParameterStore::new(
            decls(),
            vec![p("gain", d(1.0)), p("gain", d(2.0))],
            &gravity_validator(),
        )
        .unwrap();
        assert_eq!(st.get("gain"), Some(d(2.0)));
    }

    #[test]
    fn validator_checks_defaults_at_startup() {
        let no: Validator = Box::new(|_, params| {
            if params.iter().any(|(n, _)| n == "gravity_mode") {
                Err("checked".to_string())
            } else {
                Ok(())
            }
        });
        assert!(ParameterStore::new(decls(), vec![], &no).is_err());
    }

    #[test]
    fn inconsistent_declarations_are_errors() {
        let bad = [
            ParamDecl::new("g", Value::Double(-1.0), "").float_range(0.0, 1.0, 0.0),
            ParamDecl::new("g", Value::Integer(0), "").float_range(0.0, 1.0, 0.0),
            ParamDecl::new("g", Value::Double(0.0), "").float_range(1.0, 0.0, 0.0),
            ParamDecl::new("g", Value::Double(0.0), "").float_range(0.0, 1.0, -1.0),
            ParamDecl::new("g", Value::Integer(0), "").integer_range(0, 1, u64::MAX),
            ParamDecl::new("g", Value::NotSet, ""),
            ParamDecl::new("", Value::Integer(0), ""),
        ];
        for decl in bad {
            let e = ParameterStore::new(vec![decl.clone()], vec![], &accept_all()).unwrap_err();
            assert!(
                matches!(e, Error::InvalidDeclaration { .. }),
                "{decl:?}: {e}"
            );
        }
        let twice = vec![
            ParamDecl::new("g", Value::Integer(0), ""),
            ParamDecl::new("g", Value::Integer(1), ""),
        ];
        assert!(matches!(
            ParameterStore::new(twice, vec![], &accept_all()),
            Err(Error::DuplicateDeclaration { .. })
        ));
    }

    #[test]
    fn list_follows_rclcpp_prefix_and_depth() {
        let st = store();
        let names = |prefixes: &[&str], depth| {
            let prefixes: Vec<String> = prefixes.iter().map(|p| p.to_string()).collect();
            st.list(&prefixes, depth)
        };
        let all = names(&[], 0);
        assert_eq!(all.names.len(), 10);
        assert_eq!(all.prefixes, ["a", "a.b"]);
        assert!(!names(&[], 1).names.iter().any(|n| n.contains('.')));
        assert_eq!(names(&["a"], 0).names, ["a.b", "a.b.c"]);
        // The separator after the prefix counts towards depth (rclcpp counts the `.` of
        // `name[prefix.len()..]`), so depth 1 under a prefix lists only the prefix itself.
        assert!(names(&["a"], 1).names.is_empty());
        assert_eq!(names(&["a"], 2).names, ["a.b"]);
        assert_eq!(names(&["a.b"], 0).names, ["a.b", "a.b.c"]);
    }

    #[test]
    fn display_values() {
        assert_eq!(DisplayValue(&d(5.0)).to_string(), "5.0");
        assert_eq!(DisplayValue(&s("space")).to_string(), "space");
        assert_eq!(
            DisplayValue(&Value::StringArray(vec!["a".into(), "b".into()])).to_string(),
            "[a, b]"
        );
        assert_eq!(DisplayValue(&Value::Integer(-3)).to_string(), "-3");
    }
}
