# 2F-85-class parallel-jaw gripper (our own model, assets/gripper_2f85.xml) on a UR5e-like wrist.
# docs/physics.md gives the source of every figure.
name: 2f85
grip_force: 60.0     # each pad's force once closed (N); the 2F-85 grips with 20-235 N
grip_kp: 5000.0      # grip servo gain (N per m of pad closure) ...
grip_kv: 30.0        # ... and damping (N s/m): the pads never overshoot close_speed
close_speed: 0.15    # the gap between the pads closes at this speed (m/s); 2F-85: 20-150 mm/s
pad_friction: 1.0    # rubber pads on the object (explicit contact pairs)
arm_kp: 30000.0      # wrist servo stiffness (N/m) ...
arm_kv: 600.0        # ... and damping (N s/m)
arm_kp_rot: 300.0    # rotational stiffness (N m/rad) ...
arm_kv_rot: 5.0      # ... and damping (N m s/rad)
arm_force: 150.0     # force limit of the wrist (N): UR e-Series default force limit
arm_torque: 10.0     # torque limit of the wrist (N m): UR5e tool force/torque sensor range
stop_force: 100.0    # protective stop before the fingers close: wrist force above this (N) ...
stop_torque: 6.0     # ... or torque above this (N m), ...
stop_filter: 0.0     # ... each step's load, unfiltered (a low-pass was studied: docs/physics.md)
