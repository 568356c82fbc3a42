# YCB 024 bowl: procedural stand-in, 0.162 m across, 0.055 m high, 0.147 kg (YCB); a conical shell
# (4 mm wall, measured 3-4 mm) on a 4 mm floor, as 15 convex wall sectors plus the floor disc. The
# cone leans 15 deg from vertical, the real wall's slope over its top 25 mm where the pads hold it;
# so its foot is 0.132 m wide (real: 0.095 m, the real wall curves in below z = 0.02). A cone fitted
# to the whole real profile leans 31 deg and turns 20 deg in the hand when lifted (unstable).
# Friction 0.5: dry polypropylene against a rubber-like pad, typical engineering-table range 0.4-0.6.
# Header grasp on the rim: tool z down, rz = pi/2 so that the fingers close radially (tool y =
# object x), tilted 15 deg about the rim's tangent (object y) so that the pads lie flat on the
# leaning wall: euler = Ry(15 deg) * (rx = pi, rz = pi/2) = (-165 deg, 0, 90 deg). Held vertical, the
# pads touch the real bowl's curved wall along a line and it turns 20 deg in the hand (unstable);
# tilted it turns 5.5 deg (the stand-in 0 deg). TCP over the wall's middle (r = 0.0748 m at the TCP
# height), 15 mm below the rim, pads straddling the wall. The bowl is symmetric: any rz is the same.
# Real mesh: identity euler is upright.
name: bowl
mass: 0.147
friction: 0.5
grasp:
  pos: [0.0748, 0.0, 0.040]
  euler: [-2.8797932657906435, 0.0, 1.5707963267948966]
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
