//! Declared parameters with full descriptors, served over the six `rcl_interfaces`
//! parameter services, with `/parameter_events`.
//!
//! ros2-client's built-in parameter services answer `describe_parameters` with
//! `"(description missing, not implemented)"`, no ranges and no read-only flag. This module
//! replaces them: the node is created with `NodeOptions::start_parameter_services(false)` and
//! a [`ParameterServer`] serves, under `/<fully-qualified-node>/`,
//!
//! | service | type | answer |
//! |---|---|---|
//! | `list_parameters` | `rcl_interfaces/srv/ListParameters` | names by prefix and depth, as rclcpp |
//! | `get_parameters` | `rcl_interfaces/srv/GetParameters` | one value per name; `NOT_SET` for an unknown name |
//! | `get_parameter_types` | `rcl_interfaces/srv/GetParameterTypes` | one type per name; `NOT_SET` (0) for an unknown name |
//! | `describe_parameters` | `rcl_interfaces/srv/DescribeParameters` | the declared descriptor; for an unknown name an empty descriptor carrying only the name |
//! | `set_parameters` | `rcl_interfaces/srv/SetParameters` | each parameter its own transaction (some may succeed) |
//! | `set_parameters_atomically` | `rcl_interfaces/srv/SetParametersAtomically` | all or nothing |
//!
//! and publishes an `rcl_interfaces/msg/ParameterEvent` on `/parameter_events` for every
//! accepted set (and one listing every parameter as new when the server is created, as
//! rclcpp does on declaration).
//!
//! Unknown names: rclcpp with its default options (undeclared parameters not allowed)
//! answers a get, get-types or describe that names *any* undeclared parameter with an
//! *empty list* for the whole request (`ParameterNotDeclaredException` caught in
//! `parameter_service.cpp`); rclpy does the same. We answer per name instead (what rclcpp
//! does with `allow_undeclared_parameters`), so that the answer stays index-aligned with
//! the request and the known names still get their values.
//!
//! The declarations, the rules of a set (checked before the node's validator, in the order
//! listed there) and the store are pure and live in `ros_conventions::params`; this module is
//! their DDS side. The one parameter value type is
//! [`Value`] (`ros_conventions::params::Value`); ros2-client's `ParameterValue` appears only
//! here, at the wire, through [`value_to_ros`] and [`value_from_ros`].

use std::fmt;
use std::sync::Arc;

use futures::stream::{BoxStream, StreamExt};
use log::{debug, info, warn};
use ros_conventions::params::{
    Changes, DisplayValue, ParamDecl, ParamDescriptor, ParameterStore, Validator, Value,
};
use ros2_client::builtin_interfaces::Time;
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, ListParametersResult, SetParametersAtomicallyResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    MessageTypeName, Name, Node, Publisher, ReadError, RmwRequestId, Server, ServiceMapping,
    ServiceTypeName,
};
use tokio::sync::mpsc;

// The service and event QoS and the event topic live with every other topic and QoS.
pub use msgs::topics::{
    PARAMETER_EVENTS as PARAMETER_EVENTS_TOPIC, PARAMETER_EVENTS_QOS, SERVICE_QOS,
};

/// ros2-client's form of a [`Value`], variant by variant (the DDS boundary).
pub fn value_to_ros(v: Value) -> ros2_client::ParameterValue {
    use ros2_client::ParameterValue as R;
    match v {
        Value::NotSet => R::NotSet,
        Value::Boolean(b) => R::Boolean(b),
        Value::Integer(i) => R::Integer(i),
        Value::Double(d) => R::Double(d),
        Value::String(s) => R::String(s),
        Value::ByteArray(a) => R::ByteArray(a),
        Value::BooleanArray(a) => R::BooleanArray(a),
        Value::IntegerArray(a) => R::IntegerArray(a),
        Value::DoubleArray(a) => R::DoubleArray(a),
        Value::StringArray(a) => R::StringArray(a),
    }
}

/// The [`Value`] of ros2-client's `ParameterValue`, variant by variant (the DDS boundary).
pub fn value_from_ros(v: ros2_client::ParameterValue) -> Value {
    use ros2_client::ParameterValue as R;
    match v {
        R::NotSet => Value::NotSet,
        R::Boolean(b) => Value::Boolean(b),
        R::Integer(i) => Value::Integer(i),
        R::Double(d) => Value::Double(d),
        R::String(s) => Value::String(s),
        R::ByteArray(a) => Value::ByteArray(a),
        R::BooleanArray(a) => Value::BooleanArray(a),
        R::IntegerArray(a) => Value::IntegerArray(a),
        R::DoubleArray(a) => Value::DoubleArray(a),
        R::StringArray(a) => Value::StringArray(a),
    }
}

/// The wire form of a value.
fn to_wire(v: &Value) -> raw::ParameterValue {
    value_to_ros(v.clone()).into()
}

/// The wire form of a declared parameter's descriptor.
fn descriptor_to_wire(d: &ParamDescriptor) -> raw::ParameterDescriptor {
    raw::ParameterDescriptor {
        name: d.name.clone(),
        r#type: d.param_type.wire(),
        description: d.description.clone(),
        additional_constraints: d.additional_constraints.clone(),
        read_only: d.read_only,
        dynamic_typing: false,
        floating_point_range: d
            .floating_point_range
            .iter()
            .map(|r| raw::FloatingPointRange {
                from_value: r.from,
                to_value: r.to,
                step: r.step,
            })
            .collect(),
        integer_range: d
            .integer_range
            .iter()
            .map(|r| raw::IntegerRange {
                from_value: r.from,
                to_value: r.to,
                // Checked ≤ i64::MAX at declaration; the wire field is uint64.
                step: i64::try_from(r.step).unwrap_or(i64::MAX),
            })
            .collect(),
    }
}

/// The answer for an undeclared name: only the name, type `NOT_SET`, everything else
/// empty (rclcpp's default-constructed descriptor with the name filled in).
fn unknown_descriptor_wire(name: &str) -> raw::ParameterDescriptor {
    raw::ParameterDescriptor {
        name: name.to_string(),
        r#type: raw::ParameterType::NOT_SET,
        description: String::new(),
        additional_constraints: String::new(),
        read_only: false,
        dynamic_typing: false,
        floating_point_range: vec![],
        integer_range: vec![],
    }
}

/// Errors of [`ParameterServer::new`].
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The declarations or the start-up values were rejected
    /// (`ros_conventions::params::ParameterStore::new`).
    #[error(transparent)]
    Store(#[from] ros_conventions::params::Error),
    /// The node's name gave no valid service name.
    #[error("no valid service name under node '{node}': {reason}")]
    ServiceName {
        /// Fully qualified node name.
        node: String,
        /// ros2-client's complaint.
        reason: String,
    },
    /// ros2-client could not create a service or the event publisher.
    #[error("cannot create the parameter {what}: {source}")]
    Create {
        /// Which endpoint.
        what: String,
        /// ros2-client's error.
        source: ros2_client::CreateError,
    },
}

/// A `rcl_interfaces/msg/ParameterEvent` listing `params` as new or changed.
fn event(node: &str, params: &[(String, Value)], new: bool) -> raw::ParameterEvent {
    let list: Vec<raw::Parameter> = params
        .iter()
        .map(|(name, value)| raw::Parameter {
            name: name.clone(),
            value: to_wire(value),
        })
        .collect();
    let (new_parameters, changed_parameters) = if new { (list, vec![]) } else { (vec![], list) };
    raw::ParameterEvent {
        stamp: Time::now(),
        node: node.to_string(),
        new_parameters,
        changed_parameters,
        deleted_parameters: vec![],
    }
}

type SetServer = Server<SetParametersRequest, SetParametersResponse>;
type SetAtomicallyServer = Server<SetParametersRequest, SetParametersAtomicallyResponse>;

/// The six services of one node.
struct Servers {
    list: Server<ListParametersRequest, ListParametersResponse>,
    get: Server<GetParametersRequest, GetParametersResponse>,
    get_types: Server<GetParameterTypesRequest, GetParameterTypesResponse>,
    describe: Server<DescribeParametersRequest, DescribeParametersResponse>,
    set: SetServer,
    set_atomically: SetAtomicallyServer,
}

/// One received request of any of the six services.
enum Request {
    List(RmwRequestId, ListParametersRequest),
    Get(RmwRequestId, GetParametersRequest),
    GetTypes(RmwRequestId, GetParameterTypesRequest),
    Describe(RmwRequestId, DescribeParametersRequest),
    Set(RmwRequestId, SetParametersRequest),
    SetAtomically(RmwRequestId, SetParametersRequest),
    Broken(&'static str, ReadError),
}

/// Serves the declared parameters of one node over the `rcl_interfaces` services and
/// publishes `/parameter_events`. Created by [`ParameterServer::new`], run by
/// [`ParameterServer::serve`].
pub struct ParameterServer {
    store: Arc<ParameterStore>,
    validator: Validator,
    node_name: String,
    servers: Servers,
    events: Publisher<raw::ParameterEvent>,
    changes: mpsc::UnboundedSender<Changes>,
}

impl fmt::Debug for ParameterServer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ParameterServer")
            .field("node_name", &self.node_name)
            .field("store", &self.store)
            .finish_non_exhaustive()
    }
}

impl ParameterServer {
    /// Declare `decls` on `node`, apply the start-up `overrides` (see
    /// [`ParameterStore::new`]: a bad override is an [`Error::Store`] holding
    /// `InvalidStartup`, and the node must refuse to start) and create the six services and the events publisher.
    ///
    /// `node` must have been created with
    /// `NodeOptions::new().start_parameter_services(false)`: otherwise ros2-client's
    /// spinner serves the same service names too and clients get two answers (ros2-client
    /// offers no way to check this option). The node's spinner must run for discovery.
    ///
    /// Returns the server, to be run with [`serve`](Self::serve) next to the spinner, and
    /// the receiver of accepted changes (one message per accepted `set_parameters`
    /// parameter or `set_parameters_atomically` request, sent after the store was updated).
    /// The start-up values themselves are not sent: read them from
    /// [`store`](Self::store).
    pub fn new(
        node: &mut Node,
        decls: Vec<ParamDecl>,
        overrides: Vec<(String, Value)>,
        validator: Validator,
    ) -> Result<(ParameterServer, mpsc::UnboundedReceiver<Changes>), Error> {
        let store = Arc::new(ParameterStore::new(decls, overrides, &validator)?);
        let node_name = node.fully_qualified_name();
        let qos = ros2_client::QosProfile::from(SERVICE_QOS);

        macro_rules! server {
            ($service:literal, $type:literal) => {{
                let name = Name::new(&node_name, $service).map_err(|e| Error::ServiceName {
                    node: node_name.clone(),
                    reason: format!("{e:?}"),
                })?;
                node.create_server(
                    ServiceMapping::Enhanced,
                    &name,
                    &ServiceTypeName::new("rcl_interfaces", $type),
                    qos.clone(),
                    qos.clone(),
                )
                .map_err(|source| Error::Create {
                    what: concat!("service ", $service).to_string(),
                    source,
                })?
            }};
        }
        let servers = Servers {
            list: server!("list_parameters", "ListParameters"),
            get: server!("get_parameters", "GetParameters"),
            get_types: server!("get_parameter_types", "GetParameterTypes"),
            describe: server!("describe_parameters", "DescribeParameters"),
            set: server!("set_parameters", "SetParameters"),
            set_atomically: server!("set_parameters_atomically", "SetParametersAtomically"),
        };

        let events_error = |source| Error::Create {
            what: format!("event publisher on {PARAMETER_EVENTS_TOPIC}"),
            source,
        };
        let events_qos = ros2_client::QosProfile::from(PARAMETER_EVENTS_QOS);
        let topic_name = Name::parse(PARAMETER_EVENTS_TOPIC).map_err(|e| Error::ServiceName {
            node: node_name.clone(),
            reason: format!("{e:?}"),
        })?;
        let topic = node
            .create_topic(
                &topic_name,
                MessageTypeName::new("rcl_interfaces", "ParameterEvent"),
                &events_qos,
            )
            .map_err(events_error)?;
        let events = node
            .create_publisher::<raw::ParameterEvent>(&topic, Some(events_qos))
            .map_err(events_error)?;
        // As rclcpp on declaration; volatile, so only readers already matched see it.
        if let Err(e) = events.publish(event(&node_name, &store.values(), true)) {
            warn!("{node_name}: parameter event publish failed: {e:?}");
        }

        let (changes, receiver) = mpsc::unbounded_channel();
        info!("{node_name}: serving parameters {:?}", store.names());
        Ok((
            ParameterServer {
                store,
                validator,
                node_name,
                servers,
                events,
                changes,
            },
            receiver,
        ))
    }

    /// The store of current values, shared with the server.
    pub fn store(&self) -> Arc<ParameterStore> {
        Arc::clone(&self.store)
    }

    /// Answer requests until the future is dropped (e.g. its task aborted); requests are
    /// handled one at a time, in arrival order across the services. Returns only if every
    /// request stream ends, which DDS readers never do.
    pub async fn serve(self) {
        fn stream<'a, Req, Resp>(
            server: &'a Server<Req, Resp>,
            service: &'static str,
            wrap: fn(RmwRequestId, Req) -> Request,
        ) -> BoxStream<'a, Request>
        where
            Req: ros2_client::Message + Clone + Send + Sync + 'static,
            Resp: ros2_client::Message + Send + Sync + 'static,
        {
            server
                .receive_request_stream()
                .map(move |r| match r {
                    Ok((id, req)) => wrap(id, req),
                    Err(e) => Request::Broken(service, e),
                })
                .boxed()
        }
        let s = &self.servers;
        let mut requests = futures::stream::select_all([
            stream(&s.list, "list_parameters", Request::List),
            stream(&s.get, "get_parameters", Request::Get),
            stream(&s.get_types, "get_parameter_types", Request::GetTypes),
            stream(&s.describe, "describe_parameters", Request::Describe),
            stream(&s.set, "set_parameters", Request::Set),
            stream(
                &s.set_atomically,
                "set_parameters_atomically",
                Request::SetAtomically,
            ),
        ]);
        while let Some(request) = requests.next().await {
            self.handle(request).await;
        }
        warn!("{}: parameter request streams ended", self.node_name);
    }

    async fn handle(&self, request: Request) {
        let s = &self.servers;
        let node = &self.node_name;
        let sent = match request {
            Request::List(id, req) => {
                debug!("{node}: list_parameters {req:?}");
                let listed = self.store.list(&req.prefixes, req.depth);
                let result = ListParametersResult {
                    names: listed.names,
                    prefixes: listed.prefixes,
                };
                s.list
                    .async_send_response(id, ListParametersResponse { result })
                    .await
            }
            Request::Get(id, req) => {
                debug!("{node}: get_parameters {req:?}");
                let values = req
                    .names
                    .iter()
                    .map(|n| to_wire(&self.store.get(n).unwrap_or(Value::NotSet)))
                    .collect();
                s.get
                    .async_send_response(id, GetParametersResponse { values })
                    .await
            }
            Request::GetTypes(id, req) => {
                debug!("{node}: get_parameter_types {req:?}");
                let values = req
                    .names
                    .iter()
                    .map(|n| {
                        self.store
                            .descriptor(n)
                            .map_or(raw::ParameterType::NOT_SET, |d| d.param_type.wire())
                    })
                    .collect();
                s.get_types
                    .async_send_response(id, GetParameterTypesResponse { values })
                    .await
            }
            Request::Describe(id, req) => {
                debug!("{node}: describe_parameters {req:?}");
                let values = req
                    .names
                    .iter()
                    .map(|n| {
                        self.store
                            .descriptor(n)
                            .map_or_else(|| unknown_descriptor_wire(n), descriptor_to_wire)
                    })
                    .collect();
                s.describe
                    .async_send_response(id, DescribeParametersResponse { values })
                    .await
            }
            Request::Set(id, req) => {
                let outcomes = self.store.set_each(from_wire(req), &self.validator);
                let mut results = Vec::with_capacity(outcomes.len());
                for outcome in outcomes {
                    results.push(match outcome {
                        Ok(param) => {
                            self.accepted(vec![param]).await;
                            raw::SetParametersResult {
                                successful: true,
                                reason: String::new(),
                            }
                        }
                        Err(reason) => {
                            info!("{node}: set_parameters rejected: {reason}");
                            raw::SetParametersResult {
                                successful: false,
                                reason,
                            }
                        }
                    });
                }
                s.set
                    .async_send_response(id, SetParametersResponse { results })
                    .await
            }
            Request::SetAtomically(id, req) => {
                let result = match self.store.set_atomically(from_wire(req), &self.validator) {
                    Ok(params) => {
                        self.accepted(params).await;
                        raw::SetParametersResult {
                            successful: true,
                            reason: String::new(),
                        }
                    }
                    Err(reason) => {
                        info!("{node}: set_parameters_atomically rejected: {reason}");
                        raw::SetParametersResult {
                            successful: false,
                            reason,
                        }
                    }
                };
                s.set_atomically
                    .async_send_response(id, SetParametersAtomicallyResponse { result })
                    .await
            }
            Request::Broken(service, e) => {
                warn!("{node}: unreadable {service} request: {e}");
                return;
            }
        };
        if let Err(e) = sent {
            warn!("{node}: parameter service response failed: {e:?}");
        }
    }

    /// Publish the event and hand the change to the node's logic.
    async fn accepted(&self, params: Changes) {
        for (name, value) in &params {
            info!(
                "{}: parameter {name} = {}",
                self.node_name,
                DisplayValue(value)
            );
        }
        if let Err(e) = self
            .events
            .async_publish(event(&self.node_name, &params, false))
            .await
        {
            warn!("{}: parameter event publish failed: {e:?}", self.node_name);
        }
        if self.changes.send(params).is_err() {
            debug!(
                "{}: nobody receives parameter changes any more",
                self.node_name
            );
        }
    }
}

fn from_wire(req: SetParametersRequest) -> Vec<(String, Value)> {
    req.parameter
        .into_iter()
        .map(|p| {
            (
                p.name,
                value_from_ros(ros2_client::ParameterValue::from(p.value)),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    //! The wire forms; the validation rules are tested in `ros_conventions::params`.

    use super::*;
    use ros_conventions::params::accept_all;

    fn store() -> ParameterStore {
        let decls = vec![
            ParamDecl::new("gain", Value::Double(10.0), "gain").float_range(0.0, 1000.0, 0.0),
            ParamDecl::new("rate_hz", Value::Integer(100), "loop rate, Hz")
                .integer_range(1, 1000, 0)
                .read_only(),
        ];
        ParameterStore::new(decls, vec![], &accept_all()).unwrap()
    }

    fn p(name: &str, value: Value) -> (String, Value) {
        (name.to_string(), value)
    }

    fn d(v: f64) -> Value {
        Value::Double(v)
    }

    #[test]
    fn descriptors_reach_the_wire_form() {
        let st = store();
        let w = descriptor_to_wire(st.descriptor("gain").unwrap());
        assert_eq!(w.r#type, raw::ParameterType::DOUBLE);
        assert_eq!(w.floating_point_range.len(), 1);
        assert_eq!(w.floating_point_range[0].to_value, 1000.0);
        assert!(w.integer_range.is_empty());
        assert!(!w.read_only && !w.dynamic_typing);
        let w = descriptor_to_wire(st.descriptor("rate_hz").unwrap());
        assert!(w.read_only);
        assert_eq!(
            (w.integer_range[0].from_value, w.integer_range[0].to_value),
            (1, 1000)
        );
        let u = unknown_descriptor_wire("nope");
        assert_eq!((u.name.as_str(), u.r#type), ("nope", 0));
    }

    #[test]
    fn events_list_changes() {
        let e = event("/n", &[p("gain", d(2.0))], false);
        assert_eq!(e.node, "/n");
        assert!(e.new_parameters.is_empty() && e.deleted_parameters.is_empty());
        assert_eq!(e.changed_parameters[0].name, "gain");
        assert_eq!(e.changed_parameters[0].value.double_value, 2.0);
        assert_eq!(
            e.changed_parameters[0].value.ptype,
            raw::ParameterType::DOUBLE
        );
    }

    #[test]
    fn param_value_converts_to_and_from_ros2_client() {
        use ros2_client::ParameterValue as R;
        let cases = [
            (Value::NotSet, R::NotSet),
            (Value::Boolean(true), R::Boolean(true)),
            (Value::Integer(-3), R::Integer(-3)),
            (Value::Double(2.5), R::Double(2.5)),
            (Value::String("s".into()), R::String("s".into())),
            (Value::BooleanArray(vec![true]), R::BooleanArray(vec![true])),
            (Value::IntegerArray(vec![1, 2]), R::IntegerArray(vec![1, 2])),
            (Value::DoubleArray(vec![1.5]), R::DoubleArray(vec![1.5])),
            (
                Value::StringArray(vec!["a".into()]),
                R::StringArray(vec!["a".into()]),
            ),
            (Value::ByteArray(vec![7, 8]), R::ByteArray(vec![7, 8])),
        ];
        for (ours, theirs) in cases {
            assert_eq!(value_to_ros(ours.clone()), theirs);
            assert_eq!(value_from_ros(theirs), ours);
        }
    }
}
