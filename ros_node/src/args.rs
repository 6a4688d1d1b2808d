//! ROS 2 command-line arguments and parameter files (being written).
