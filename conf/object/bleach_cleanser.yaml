# YCB 021 bleach cleanser: procedural stand-in, 0.100 x 0.066 x 0.251 m, 1.131 kg (YCB); four
# stacked hulls (tapering body, upper body with the handle, neck, cap), long side along x, the upper
# part and cap offset 9-11 mm towards +x as in the real bottle. Friction 0.5: dry polyethylene
# against a rubber-like pad, typical engineering-table range 0.4-0.6.
# Header grasp: tool z down (rx = pi); fingers close along y, across the thin side. The cap (30 mm,
# 12 mm tall) cannot hold 1.1 kg, so the pads hold the upper body, 0.050-0.054 m thick between
# z = 0.18 and 0.21 (below the 85 mm stroke). TCP 38 mm below the top (z = 0.2126), over the upper
# body's centre (x = 0.010): the 38 mm pads span z 0.194-0.232 and hold z 0.194-0.213; the palm
# face, 44 mm above the TCP, stops 6 mm above the cap.
# Real mesh: identity euler is upright and already has the long side along x.
name: bleach_cleanser
mass: 1.131
friction: 0.5
grasp:
  pos: [0.010, 0.0, 0.2126]
  euler: [3.141592653589793, 0.0, 0.0]
timestep: null  # the default 4 ms (sim.timestep; the mug has its own)
mesh: null
scale: 1.0
euler: [0.0, 0.0, 0.0]
coacd:
  threshold: 0.05
  max_hulls: 8
  max_hull_vertices: 48
  seed: 0
  resolution: 2000
  preprocess_resolution: 50
  mcts_iterations: 150
# A half turn about the vertical axis leaves the bottle's shape (to the handle's offset) and its
# grasp the same.
symmetry:
  yaw: half_turn
  axis_xy: [0.0, 0.0]
  until_seen: null
