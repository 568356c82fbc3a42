# YCB 006 mustard bottle: procedural stand-in, 0.096 x 0.057 x 0.191 m, 0.603 kg (YCB); four stacked
# hulls (lower body, waisted upper body, shoulder, cap with nozzle) of elliptic cross-section, long
# side along x. Friction 0.5: dry polyethylene/polypropylene against a rubber-like pad, typical
# engineering-table range 0.4-0.6.
# Header grasp: tool z down (rx = pi); fingers close along y, across the thin side. The cap is a
# 40 mm cylinder only 16 mm tall under a tapering nozzle, too little for 0.6 kg, so the pads hold the
# top of the upper body instead, whose thin side stays 0.051-0.053 m wide from z = 0.12 to 0.15
# (below the 85 mm stroke). TCP 38 mm below the top (z = 0.153): the 38 mm pads span z 0.134-0.172
# and hold the flat sides between z = 0.134 and 0.147; the gripper's palm face, 44 mm above the
# TCP, then stops 6 mm above the nozzle. A deeper grasp would land the palm on the nozzle.
# Real mesh: identity euler is upright; its long side lies at -21 deg from x, so
# euler [0, 0, 0.362] (20.75 deg) aligns it with this stand-in (and with this grasp).
name: mustard_bottle
mass: 0.603
friction: 0.5
grasp:
  pos: [0.0, 0.0, 0.153]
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
# A half turn about the vertical axis leaves the bottle's shape (to the cap's offset) and its grasp
# the same.
symmetry:
  yaw: half_turn
  axis_xy: [0.0, 0.0]
  until_seen: null
