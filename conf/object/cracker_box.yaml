# YCB 003 cracker box: procedural stand-in, a 0.060 x 0.158 x 0.210 m box (thin side along x),
# 0.411 kg (YCB). Friction 0.6: dry paperboard, from typical engineering-table values for paper or
# cardboard (0.4-0.6 on itself, higher on rubber); MuJoCo uses the larger of the two geoms' values,
# so the gripper pads' friction decides if it is higher.
# Header grasp: tool z down (rx = pi), rz = pi/2 turns the closing axis (tool y) onto the box's thin
# x side (0.060 m, well inside the 85 mm stroke). TCP 20 mm below the top, so a 38 mm pad spans
# z 0.171-0.209 and stays under the top face; the palm face, 44 mm above the TCP, stays
# 24 mm above the box.
# Real mesh (object.mesh=.../003_cracker_box/textured.obj): identity euler is upright
# and already has the thin side along x; its bulged cardboard makes it 0.072 x 0.164 x 0.213 m.
name: cracker_box
mass: 0.411
friction: 0.6
grasp:
  pos: [0.0, 0.0, 0.19]
  euler: [3.141592653589793, 0.0, 1.5707963267948966]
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
# A half turn about the vertical axis leaves the box's shape and its grasp the same (the print
# differs, which the base planner does not need).
symmetry:
  yaw: half_turn
  axis_xy: [0.0, 0.0]
  until_seen: null
