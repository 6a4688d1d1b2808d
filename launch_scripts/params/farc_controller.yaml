# Parameters of the farc_controller node (ROS 2 parameter-file format).
# Every parameter, its default and range: README "ROS 2 interface", or `ros2 param describe`.
# The default law is farc-learning (README "Which is the default, and why"); the farc.*
# and fuzzy.* values below are the paper's Table 2 for controller: farc / farc-printed.
farc_controller:
  ros__parameters:
    controller: farc-learning # farc-learning | farc | farc-printed | pd
    gravity_mode: ground      # only the PD's gravity term follows it
    rate_hz: 1000             # read-only
    joints: [joint1, joint2]  # read-only; commands are in this order
    state_timeout: 0.05       # s; stale state -> zero torque
    torque_limit: [200.0, 200.0]  # N m per joint, as a real actuator; 0 = none (the paper)
    monitor_every: 10         # reference / tracking error every 10 periods (100 Hz)
    farc:
      alpha: [500.0, 500.0]
      beta: 500.0
      lambda: [50.0, 50.0]
      lambda_u: 5.0
      lambda_w: 5.0
      epsilon: 0.1            # Table 2 prints 0.001 (see docs/paper-notes.md)
      eta0: 0.001
      lambda0: 0.001
      delta0: 1.0
      delta_min: 0.001
    trajectory:
      kind: circle
      centre: [0.85, 0.0]
      radius: 0.3
      omega: 1.5707963267948966
      link_lengths: [1.0, 1.0]
      elbow: positive
