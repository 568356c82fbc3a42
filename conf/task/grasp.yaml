# Top-down grasp (DESIGN.md's protocol): pre-grasp 10 cm back along the approach axis, approach,
# close, lift 12 cm, hold. Times in seconds; with sim.timestep 0.004 this is 250 steps per cell.
name: grasp
pregrasp_offset: 0.10
approach_time: 0.3
close_time: 0.25
lift_time: 0.3
hold_time: 0.15
lift_height: 0.12
lifted_min: 0.08         # the object's origin must end at least this high (m)
slip_translation: 0.01   # unstable beyond this slide of the grasp point in the hand (m) ...
slip_rotation: 0.1745    # ... or this turn in the hand (rad, 10 deg), from closed to the end
touch_min: 0.5           # a pad touches when its touch sensor reads above this (N)
max_speed: 50.0          # any joint faster than this (m/s, rad/s) means the simulation diverged
