# YCB 025 mug: procedural stand-in, 0.117 x 0.093 x 0.081 m with the handle on +x, 0.118 kg (YCB);
# a 2 mm wall that flares from 0.083 m at the foot to the 0.093 m rim (the real mug is straight with
# a rolled lip; one convex sector cannot hold both), a 6 mm floor, 12 wall sectors, a floor disc and
# 3 handle bars: 16 hulls. The body axis is at x = -0.0123 (the bounds include the handle).
# Friction 0.5: dry polypropylene against a rubber-like pad, typical engineering-table range 0.4-0.6.
# Header grasp on the rim, opposite the handle: tool z down (rx = pi), rz = pi/2 so that the fingers
# close radially along object x; TCP 41 mm from the axis (x = -0.0123 - 0.041), between the real
# wall (r 0.039-0.041 m) and the stand-in's (r 0.042-0.045 m at that height), 21 mm below the rim,
# pads straddling the wall. Lower than the first grasp (15 mm below the rim), whose pads pressed
# the real mug's rolled lip (r up to 0.046 m over its top 8 mm) with their top edge, so that the
# held mug crept 1.7 mm over the hold; here they lie on the straight wall below it (creep 0.2 mm;
# `benchmarks/physics.py creep`, docs/physics.md).
# Real mesh: identity euler is upright with the handle on +x, as here.
# Timestep 1 ms (the other objects 4 ms): at 4 ms, halving the step changed 4.0 % of the stand-in's
# near-grasp cells and 2.5 % of the real mug's, past the protocol's 1 %; at 1 ms 1.0 and 0.5 %
# (pads landing on the 2 mm rim; docs/physics.md, the timestep study). 2,950 steps a cell, 4x the
# CPU. `sim.timestep=` on the command line wins over it.
name: mug
mass: 0.118
friction: 0.5
grasp:
  pos: [-0.0533, 0.0, 0.060]
  euler: [3.141592653589793, 0.0, 1.5707963267948966]
timestep: 0.001
mesh: null
scale: 1.0
euler: [0.0, 0.0, 0.0]
coacd:
  threshold: 0.05
  max_hulls: 16
  max_hull_vertices: 48
  seed: 0
  resolution: 2000
  preprocess_resolution: 50
  mcts_iterations: 150
# The body is round about its axis (x = -0.0123): while the handle is hidden any turn is a twin of
# the estimate; once the handle has been seen its yaw is known.
symmetry:
  yaw: any
  axis_xy: [-0.0123, 0.0]
  until_seen: handle
