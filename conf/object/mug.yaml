# YCB 025 mug: procedural stand-in, 0.117 x 0.093 x 0.081 m with the handle on +x, 0.118 kg (YCB);
# a 2 mm wall that flares from 0.083 m at the foot to the 0.093 m rim (the real mug is straight with
# a rolled lip; one convex sector cannot hold both), a 6 mm floor, 12 wall sectors, a floor disc and
# 3 handle bars: 16 hulls. The body axis is at x = -0.0123 (the bounds include the handle).
# Friction 0.5: dry polypropylene against a rubber-like pad, typical engineering-table range 0.4-0.6.
# Header grasp on the rim, opposite the handle: tool z down (rx = pi), rz = pi/2 so that the fingers
# close radially along object x; TCP over the wall's middle (r = 0.0445 m from the axis at the TCP
# height, x = -0.0123 - 0.0445), 15 mm below the rim, pads straddling the wall.
# Real mesh: identity euler is upright with the handle on +x, as here.
name: mug
mass: 0.118
friction: 0.5
grasp:
  pos: [-0.0568, 0.0, 0.066]
  euler: [3.141592653589793, 0.0, 1.5707963267948966]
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
