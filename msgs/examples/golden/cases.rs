//! The fixed message values of the golden CDR test.
//!
//! `tests/python/golden_cases.py` builds the same values with rclpy's message
//! classes, case by case under the same names; the pytest compares the bytes
//! both sides produce and decodes each side's bytes on the other side. Keep
//! the two files in step.
//!
//! The values are chosen to exercise the CDR layout: strings of every length
//! modulo 4 (so that the padding before the next `u32`/`f64` varies),
//! multi-byte UTF-8, negative times, empty and non-empty `float64[]`
//! sequences at different offsets, nonzero covariances, several diagnostic
//! statuses with and without key-values, and defaults (`Quaternion` w = 1).

use msgs::{
    Clock, DiagnosticArray, DiagnosticStatus, Float64MultiArray, Header, JointState, KeyValue,
    MultiArrayDimension, MultiArrayLayout, Odometry, Parameter, ParameterEvent, ParameterValue,
    Point, PointStamped, Pose, PoseWithCovariance, Quaternion, RosMessage, Time, Twist,
    TwistWithCovariance, Vector3, Vector3Stamped,
};

/// One golden case with its type erased.
pub trait Case {
    /// Case name, shared with the Python side.
    fn name(&self) -> &'static str;
    /// Full ROS type name, e.g. `sensor_msgs/msg/JointState`.
    fn type_name(&self) -> &'static str;
    /// Our CDR bytes of the value.
    fn encode(&self) -> Vec<u8>;
    /// Decodes `bytes` as this case's type and compares with the value.
    fn check_decode(&self, bytes: &[u8]) -> Result<(), String>;
}

struct Typed<T> {
    name: &'static str,
    make: fn() -> T,
}

impl<T: RosMessage> Case for Typed<T> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn type_name(&self) -> &'static str {
        T::TYPE_NAME
    }
    fn encode(&self) -> Vec<u8> {
        msgs::to_cdr_le(&(self.make)()).expect("our types always serialize")
    }
    fn check_decode(&self, bytes: &[u8]) -> Result<(), String> {
        let got: T = msgs::from_cdr(bytes).map_err(|e| e.to_string())?;
        let want = (self.make)();
        if got == want {
            Ok(())
        } else {
            Err(format!("decoded {got:?}, expected {want:?}"))
        }
    }
}

fn case<T: RosMessage>(name: &'static str, make: fn() -> T) -> Box<dyn Case> {
    Box::new(Typed { name, make })
}

fn t(sec: i32, nanosec: u32) -> Time {
    Time { sec, nanosec }
}

fn header(sec: i32, nanosec: u32, frame_id: &str) -> Header {
    Header::new(t(sec, nanosec), frame_id)
}

fn point() -> Point {
    Point {
        x: 1.0,
        y: -2.5,
        z: 1e-12,
    }
}

fn quaternion() -> Quaternion {
    Quaternion {
        x: 0.1,
        y: -0.2,
        z: 0.3,
        w: 0.9273618495495703,
    }
}

fn vector3() -> Vector3 {
    Vector3 {
        x: -9.81,
        y: 0.0,
        z: 7.5,
    }
}

fn pose() -> Pose {
    Pose {
        position: point(),
        orientation: quaternion(),
    }
}

fn twist() -> Twist {
    Twist {
        linear: Vector3 {
            x: 0.1,
            y: 0.2,
            z: 0.3,
        },
        angular: Vector3 {
            x: -0.01,
            y: -0.02,
            z: -0.03,
        },
    }
}

fn pose_with_covariance() -> PoseWithCovariance {
    PoseWithCovariance {
        pose: pose(),
        covariance: std::array::from_fn(|i| (i as f64 + 1.0) / 7.0),
    }
}

fn twist_with_covariance() -> TwistWithCovariance {
    TwistWithCovariance {
        twist: twist(),
        covariance: std::array::from_fn(|i| -((i * i) as f64) / 3.0),
    }
}

fn strings(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

/// All cases, in a fixed order.
pub fn cases() -> Vec<Box<dyn Case>> {
    vec![
        // Defaults of every type: also pins Quaternion's w = 1.
        case("time_default", Time::default),
        case("header_default", Header::default),
        case("joint_state_default", JointState::default),
        case(
            "multi_array_dimension_default",
            MultiArrayDimension::default,
        ),
        case("multi_array_layout_default", MultiArrayLayout::default),
        case("float64_multi_array_default", Float64MultiArray::default),
        case("point_default", Point::default),
        case("quaternion_default", Quaternion::default),
        case("vector3_default", Vector3::default),
        case("pose_default", Pose::default),
        case("twist_default", Twist::default),
        case("pose_with_covariance_default", PoseWithCovariance::default),
        case(
            "twist_with_covariance_default",
            TwistWithCovariance::default,
        ),
        case("point_stamped_default", PointStamped::default),
        case("vector3_stamped_default", Vector3Stamped::default),
        case("odometry_default", Odometry::default),
        case("key_value_default", KeyValue::default),
        case("diagnostic_status_default", DiagnosticStatus::default),
        case("diagnostic_array_default", DiagnosticArray::default),
        case("clock_default", Clock::default),
        case("parameter_value_default", ParameterValue::default),
        case("parameter_default", Parameter::default),
        case("parameter_event_default", ParameterEvent::default),
        // Non-trivial values.
        case("time_negative", || Time::from_nanos(-1_500_000_001)),
        case("time_extremes", || t(i32::MAX, 999_999_999)),
        case("header_base_link", || {
            header(1_700_000_000, 123_456_789, "base_link")
        }),
        case("joint_state_3dof", || JointState {
            header: header(-3, 250_000_000, ""),
            name: strings(&["shoulder_pitch", "ellbogen_ä", "手首"]),
            position: vec![0.5, -1.25, std::f64::consts::PI],
            velocity: vec![-0.0, 1e-300, 2.5e300],
            effort: vec![12.5, -7.75, 0.001],
        }),
        case("joint_state_positions_only", || JointState {
            header: header(42, 1, "q"),
            name: strings(&[
                "j1", "j22", "j333", "j4444", "j55555", "j666666", "j7777777",
            ]),
            position: vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7],
            velocity: vec![],
            effort: vec![],
        }),
        case("joint_state_velocity_only", || JointState {
            header: header(0, 999_999_999, "ab"),
            name: strings(&["a"]),
            position: vec![],
            velocity: vec![-1.0],
            effort: vec![],
        }),
        case("multi_array_dimension_joints", || MultiArrayDimension {
            label: "joints".into(),
            size: 7,
            stride: 7,
        }),
        case("multi_array_layout_2d", || MultiArrayLayout {
            dim: vec![
                MultiArrayDimension {
                    label: "rows".into(),
                    size: 3,
                    stride: 6,
                },
                MultiArrayDimension {
                    label: "cols".into(),
                    size: 2,
                    stride: 2,
                },
            ],
            data_offset: 1,
        }),
        case("float64_multi_array_commands", || {
            Float64MultiArray::from_data(vec![1.5, -2.25, 0.0, 1e-9, -1e9, 3.0, 4.0])
        }),
        case("float64_multi_array_labelled", || {
            Float64MultiArray::vector("torque_Nm", vec![0.25, -0.5, 0.75])
        }),
        case("float64_multi_array_2d", || Float64MultiArray {
            layout: MultiArrayLayout {
                dim: vec![
                    MultiArrayDimension {
                        label: "rows".into(),
                        size: 3,
                        stride: 6,
                    },
                    MultiArrayDimension {
                        label: "c".into(),
                        size: 2,
                        stride: 2,
                    },
                ],
                data_offset: 1,
            },
            data: vec![f64::MAX, f64::MIN_POSITIVE, -1.0, 2.0, -3.0, 4.0, 5e-324],
        }),
        case("point", point),
        case("quaternion", quaternion),
        case("vector3", vector3),
        case("pose", pose),
        case("twist", twist),
        case("pose_with_covariance", pose_with_covariance),
        case("twist_with_covariance", twist_with_covariance),
        case("point_stamped", || PointStamped {
            header: header(12, 5, "ee_frame_ü"),
            point: point(),
        }),
        case("vector3_stamped", || Vector3Stamped {
            header: header(-1, 999_999_999, "world"),
            vector: vector3(),
        }),
        case("odometry", || Odometry {
            header: header(86_400, 500, "orbit_lvlh"),
            child_frame_id: "base_body".into(),
            pose: pose_with_covariance(),
            twist: twist_with_covariance(),
        }),
        case("key_value", || KeyValue::new("kp", "12.5")),
        case("diagnostic_status_warn", || DiagnosticStatus {
            level: DiagnosticStatus::WARN,
            name: "farc_controller: loop".into(),
            message: "3 overruns in the last 10 s".into(),
            hardware_id: "cpu0".into(),
            values: vec![
                KeyValue::new("overruns", "3"),
                KeyValue::new("period_us", "1000"),
                KeyValue::new("max_exec_us", "1234.5"),
            ],
        }),
        case("diagnostic_array", || DiagnosticArray {
            header: header(100, 1, ""),
            status: vec![
                DiagnosticStatus::new(DiagnosticStatus::OK, "plant_sim: integrator", "ok"),
                DiagnosticStatus {
                    level: DiagnosticStatus::ERROR,
                    name: "farc_controller: adaptation".into(),
                    message: "θ diverged: ‖θ‖ = 1e6".into(),
                    hardware_id: String::new(),
                    values: vec![KeyValue::new("norm_theta", "1e6")],
                },
                DiagnosticStatus {
                    level: DiagnosticStatus::STALE,
                    name: "x".into(),
                    message: String::new(),
                    hardware_id: "hw/ä".into(),
                    values: vec![KeyValue::new("a", ""), KeyValue::new("", "bc")],
                },
            ],
        }),
        case("clock", || Clock::from_nanos(3_600_000_000_123)),
        case("parameter_event", || ParameterEvent {
            stamp: t(12, 500_000_000),
            node: "/plant_sim".into(),
            new_parameters: vec![],
            changed_parameters: vec![
                Parameter {
                    name: "gravity_mode".into(),
                    value: ParameterValue::string("space"),
                },
                Parameter {
                    name: "mixed".into(),
                    value: ParameterValue {
                        type_: msgs::rcl_interfaces::parameter_type::DOUBLE_ARRAY,
                        bool_value: true,
                        integer_value: -7,
                        double_value: 0.25,
                        string_value: "ä".into(),
                        byte_array_value: vec![1, 2, 3],
                        bool_array_value: vec![true, false],
                        integer_array_value: vec![i64::MIN, 5],
                        double_array_value: vec![200.0, -1.5],
                        string_array_value: vec!["j1".into(), "joint_2".into()],
                    },
                },
            ],
            deleted_parameters: vec![Parameter {
                name: "old".into(),
                value: ParameterValue::default(),
            }],
        }),
    ]
}
