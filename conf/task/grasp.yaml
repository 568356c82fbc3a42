# Top-down grasp (DESIGN.md's protocol, docs/physics.md): pre-grasp 10 cm back along the approach
# axis, approach, close, lift 10 cm, hold 1 s. Times in seconds; with sim.timestep 0.004 this is
# 738 steps per cell. Arm motions are smoothsteps: peak acceleration 6 d / T^2 <= max_accel.
name: grasp
pregrasp_offset: 0.10
approach_time: 0.6
close_time: 0.75         # the pads close at gripper.close_speed within it, then the grip settles
lift_time: 0.6
hold_time: 1.0
lift_height: 0.10
max_accel: 2.0           # m/s^2, the arm's acceleration limit for approach and lift
lifted_min: 0.05         # lifted: the object's centre of mass rose at least this much (m) ...
table_clearance: 0.002   # ... its lowest point ends at least this far above the table (m) ...
touch_min: 0.5           # ... and both pads touch it: their touch sensors read above this (N)
slip_translation: 0.01   # unstable beyond this slide of the grasp point in the hand (m) ...
slip_rotation: 0.1745    # ... or this turn in the hand (rad, 10 deg), from closed to the end of the hold
max_speed: 50.0          # any joint faster than this (m/s, rad/s) at any step: diverged
