"""The venv and launch_scripts/python_env.sh give a working rclpy.

Invariant: rclpy on rmw_fastrtps_cpp creates a node and a publisher and a
subscription in one process exchange a std_msgs/String, on the test's own
ROS_DOMAIN_ID.
"""

from __future__ import annotations

import os
import time

import rclpy
from std_msgs.msg import String


def test_environment_is_the_one_python_env_sh_sets():
    assert rclpy.get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"
    venv = os.environ.get("FARC_VENV")
    assert venv, "source launch_scripts/python_env.sh before running the tests"
    assert os.environ["LD_LIBRARY_PATH"].split(":")[0] == os.path.join(venv, "lib")
    assert os.environ["AMENT_PREFIX_PATH"].split(":")[0] == venv


def test_ament_index_finds_the_message_packages():
    from ament_index_python.packages import get_package_share_directory

    for pkg in ("std_msgs", "sensor_msgs", "rosgraph_msgs", "diagnostic_msgs"):
        share = get_package_share_directory(pkg)
        assert os.path.isdir(share), pkg


def test_string_round_trip_in_one_process(rclpy_node, rclpy_context, ros_domain_id):
    assert rclpy_context.get_domain_id() == ros_domain_id
    received: list[str] = []
    rclpy_node.create_subscription(String, "/farc_smoke", lambda m: received.append(m.data), 10)
    pub = rclpy_node.create_publisher(String, "/farc_smoke", 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(rclpy_node)
    deadline = time.monotonic() + 10.0
    while not received and time.monotonic() < deadline:
        pub.publish(String(data="héllo farc"))
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    assert received and received[0] == "héllo farc"
