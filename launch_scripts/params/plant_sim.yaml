# Parameters of the plant_sim node (ROS 2 parameter-file format).
# Every parameter, its default and range: README "ROS 2 interface", or `ros2 param describe`.
plant_sim:
  ros__parameters:
    gravity_mode: ground      # ground | space, switchable at run time
    rate_hz: 1000             # joint-state rate, read-only
    max_substep: 0.00025      # s, RK4 step bound between events
    joints: [joint1, joint2]  # read-only
    arm_file: ""              # "" = Table 1 arm; else a TOML like plant_sim/config/paper_arm.toml
    gravity: [0.0, -9.81]     # m/s^2, ground model
    # initial_positions / initial_velocities default to the start of the Table 2 circle
    command_timeout: 0.1      # s without a valid command -> zero torque
    lockstep: false
