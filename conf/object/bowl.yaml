# YCB 024 bowl: procedural stand-in, 0.162 m across, 0.055 m high, 0.147 kg (YCB); a conical shell
# (4 mm wall, measured 3-4 mm) on a 4 mm floor, as 15 convex wall sectors plus the floor disc. The
# cone leans 15 deg from vertical, the real wall's slope over its top 25 mm where the pads hold it;
# so its foot is 0.132 m wide (real: 0.095 m, the real wall curves in below z = 0.02). A cone fitted
# to the whole real profile leans 31 deg and turns 20 deg in the hand when lifted (unstable).
# Friction 0.5: dry polypropylene against a rubber-like pad, typical engineering-table range 0.4-0.6.
# Header grasp on the rim: tool z down, rz = pi/2 so that the fingers close radially (tool y =
# object x), tilted 30 deg about the rim's tangent (object y): euler = Ry(30 deg) * (rx = pi,
# rz = pi/2) = (-150 deg, 0, 90 deg); TCP at r = 0.071 m, 12 mm below the rim, the middle of the real
# wall (3.5 mm thick, r 0.069-0.073 m there), the pads straddling it. Chosen by a search
# (`benchmarks/physics.py grasp`, docs/physics.md): held vertical or tilted less, the pads touch the
# real bowl's curved wall near one edge and it rolls 10-28 deg in the hand as it is lifted
# (unstable; the earlier 15 deg tilt rolled 19 deg); at 30 deg the nominal grasp and its ten
# neighbours 5 mm / 5 deg away succeed on the real mesh and on the stand-in. The bowl is symmetric:
# any rz is the same. Real mesh: identity euler is upright.
name: bowl
mass: 0.147
friction: 0.5
grasp:
  pos: [0.071, 0.0, 0.043]
  euler: [-2.6179938779914944, 0.0, 1.5707963267948966]
timestep: null  # the default 4 ms (sim.timestep; the mug has its own)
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
# Any turn about its axis leaves the bowl (and a rim grasp) the same.
symmetry:
  yaw: any
  axis_xy: [0.0, 0.0]
  until_seen: null
