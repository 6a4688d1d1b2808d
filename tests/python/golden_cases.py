"""The golden CDR cases, built with rclpy's real message classes.

Mirror of ``msgs/examples/golden/cases.rs``: same case names, same values.
``CASES`` maps each case name to a zero-argument function returning a fresh
message, so every caller gets its own object.
"""

from __future__ import annotations

import math
from typing import Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    Point,
    PointStamped,
    Pose,
    PoseWithCovariance,
    Quaternion,
    Twist,
    TwistWithCovariance,
    Vector3,
    Vector3Stamped,
)
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout

I32_MAX = 2**31 - 1
F64_MAX = 1.7976931348623157e308
F64_MIN_POSITIVE = 2.2250738585072014e-308  # Rust f64::MIN_POSITIVE
F64_MIN_SUBNORMAL = 5e-324


def ros_type_name(cls: type) -> str:
    """``sensor_msgs/msg/JointState`` for rclpy's ``JointState`` class."""
    package = cls.__module__.split(".")[0]
    return f"{package}/msg/{cls.__name__}"


def time_from_nanos(nanos: int) -> Time:
    """Normalised like msgs::Time::from_nanos (floor division)."""
    sec, nanosec = divmod(nanos, 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def t(sec: int, nanosec: int) -> Time:
    return Time(sec=sec, nanosec=nanosec)


def header(sec: int, nanosec: int, frame_id: str) -> Header:
    return Header(stamp=t(sec, nanosec), frame_id=frame_id)


def point() -> Point:
    return Point(x=1.0, y=-2.5, z=1e-12)


def quaternion() -> Quaternion:
    return Quaternion(x=0.1, y=-0.2, z=0.3, w=0.9273618495495703)


def vector3() -> Vector3:
    return Vector3(x=-9.81, y=0.0, z=7.5)


def pose() -> Pose:
    return Pose(position=point(), orientation=quaternion())


def twist() -> Twist:
    return Twist(
        linear=Vector3(x=0.1, y=0.2, z=0.3),
        angular=Vector3(x=-0.01, y=-0.02, z=-0.03),
    )


def pose_with_covariance() -> PoseWithCovariance:
    return PoseWithCovariance(pose=pose(), covariance=[(i + 1.0) / 7.0 for i in range(36)])


def twist_with_covariance() -> TwistWithCovariance:
    return TwistWithCovariance(twist=twist(), covariance=[-float(i * i) / 3.0 for i in range(36)])


def dims(*spec: tuple[str, int, int]) -> list[MultiArrayDimension]:
    return [MultiArrayDimension(label=label, size=size, stride=stride) for label, size, stride in spec]


def diagnostic_array() -> DiagnosticArray:
    return DiagnosticArray(
        header=header(100, 1, ""),
        status=[
            DiagnosticStatus(level=DiagnosticStatus.OK, name="plant_sim: integrator", message="ok"),
            DiagnosticStatus(
                level=DiagnosticStatus.ERROR,
                name="farc_controller: adaptation",
                message="θ diverged: ‖θ‖ = 1e6",
                hardware_id="",
                values=[KeyValue(key="norm_theta", value="1e6")],
            ),
            DiagnosticStatus(
                level=DiagnosticStatus.STALE,
                name="x",
                message="",
                hardware_id="hw/ä",
                values=[KeyValue(key="a", value=""), KeyValue(key="", value="bc")],
            ),
        ],
    )


CASES: dict[str, Callable[[], object]] = {
    # Defaults of every type: also pins Quaternion's w = 1.
    "time_default": Time,
    "header_default": Header,
    "joint_state_default": JointState,
    "multi_array_dimension_default": MultiArrayDimension,
    "multi_array_layout_default": MultiArrayLayout,
    "float64_multi_array_default": Float64MultiArray,
    "point_default": Point,
    "quaternion_default": Quaternion,
    "vector3_default": Vector3,
    "pose_default": Pose,
    "twist_default": Twist,
    "pose_with_covariance_default": PoseWithCovariance,
    "twist_with_covariance_default": TwistWithCovariance,
    "point_stamped_default": PointStamped,
    "vector3_stamped_default": Vector3Stamped,
    "odometry_default": Odometry,
    "key_value_default": KeyValue,
    "diagnostic_status_default": DiagnosticStatus,
    "diagnostic_array_default": DiagnosticArray,
    "clock_default": Clock,
    "parameter_value_default": ParameterValue,
    "parameter_default": Parameter,
    "parameter_event_default": ParameterEvent,
    # Non-trivial values.
    "time_negative": lambda: time_from_nanos(-1_500_000_001),
    "time_extremes": lambda: t(I32_MAX, 999_999_999),
    "header_base_link": lambda: header(1_700_000_000, 123_456_789, "base_link"),
    "joint_state_3dof": lambda: JointState(
        header=header(-3, 250_000_000, ""),
        name=["shoulder_pitch", "ellbogen_ä", "手首"],
        position=[0.5, -1.25, math.pi],
        velocity=[-0.0, 1e-300, 2.5e300],
        effort=[12.5, -7.75, 0.001],
    ),
    "joint_state_positions_only": lambda: JointState(
        header=header(42, 1, "q"),
        name=["j1", "j22", "j333", "j4444", "j55555", "j666666", "j7777777"],
        position=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7],
    ),
    "joint_state_velocity_only": lambda: JointState(
        header=header(0, 999_999_999, "ab"), name=["a"], velocity=[-1.0]
    ),
    "multi_array_dimension_joints": lambda: MultiArrayDimension(label="joints", size=7, stride=7),
    "multi_array_layout_2d": lambda: MultiArrayLayout(
        dim=dims(("rows", 3, 6), ("cols", 2, 2)), data_offset=1
    ),
    "float64_multi_array_commands": lambda: Float64MultiArray(
        data=[1.5, -2.25, 0.0, 1e-9, -1e9, 3.0, 4.0]
    ),
    "float64_multi_array_labelled": lambda: Float64MultiArray(
        layout=MultiArrayLayout(dim=dims(("torque_Nm", 3, 3))), data=[0.25, -0.5, 0.75]
    ),
    "float64_multi_array_2d": lambda: Float64MultiArray(
        layout=MultiArrayLayout(dim=dims(("rows", 3, 6), ("c", 2, 2)), data_offset=1),
        data=[F64_MAX, F64_MIN_POSITIVE, -1.0, 2.0, -3.0, 4.0, F64_MIN_SUBNORMAL],
    ),
    "point": point,
    "quaternion": quaternion,
    "vector3": vector3,
    "pose": pose,
    "twist": twist,
    "pose_with_covariance": pose_with_covariance,
    "twist_with_covariance": twist_with_covariance,
    "point_stamped": lambda: PointStamped(header=header(12, 5, "ee_frame_ü"), point=point()),
    "vector3_stamped": lambda: Vector3Stamped(header=header(-1, 999_999_999, "world"), vector=vector3()),
    "odometry": lambda: Odometry(
        header=header(86_400, 500, "orbit_lvlh"),
        child_frame_id="base_body",
        pose=pose_with_covariance(),
        twist=twist_with_covariance(),
    ),
    "key_value": lambda: KeyValue(key="kp", value="12.5"),
    "diagnostic_status_warn": lambda: DiagnosticStatus(
        level=DiagnosticStatus.WARN,
        name="farc_controller: loop",
        message="3 overruns in the last 10 s",
        hardware_id="cpu0",
        values=[
            KeyValue(key="overruns", value="3"),
            KeyValue(key="period_us", value="1000"),
            KeyValue(key="max_exec_us", value="1234.5"),
        ],
    ),
    "diagnostic_array": diagnostic_array,
    "clock": lambda: Clock(clock=time_from_nanos(3_600_000_000_123)),
    "parameter_event": lambda: ParameterEvent(
        stamp=t(12, 500_000_000),
        node="/plant_sim",
        new_parameters=[],
        changed_parameters=[
            Parameter(name="gravity_mode", value=ParameterValue(type=4, string_value="space")),
            Parameter(
                name="mixed",
                value=ParameterValue(
                    type=8,
                    bool_value=True,
                    integer_value=-7,
                    double_value=0.25,
                    string_value="ä",
                    byte_array_value=[b"\x01", b"\x02", b"\x03"],
                    bool_array_value=[True, False],
                    integer_array_value=[-(2**63), 5],
                    double_array_value=[200.0, -1.5],
                    string_array_value=["j1", "joint_2"],
                ),
            ),
        ],
        deleted_parameters=[Parameter(name="old", value=ParameterValue())],
    ),
}
