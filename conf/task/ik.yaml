# IK availability at an estimated base pose (the seed paper's second task). The mobile manipulator
# (assets/ur5e_base.xml: UR5e-class arm on a 0.70 x 0.56 m base) is driven to the base pose T_ob
# chosen relative to the estimated object; the object's grasp (conf/object/*.yaml, tool frame) must
# then be reached at the true object. Outcome codes: 1 failure, 2 success, 4 invalid (the base
# footprint overlaps the table).
# T_ob (object -> base): planar, the base stands on the floor. The object sits 0.15 m behind the
# table's near edge; the base centre 0.65 m in front of the object, facing it (+x), leaves 0.15 m
# between the base's front and the table and 0.45 m from the arm's mount to the object.
name: ik
base_pos: [-0.65, 0.0]   # base footprint centre in the object frame (m)
base_yaw: 0.0            # base heading in the object frame (rad); 0 faces the object
# Damped least squares, all cells and restarts vmapped, a fixed budget (no early exit).
# steps_per_cell of the sweep = iterations x restarts (forward-kinematics passes per cell).
restarts: 8              # seeds: a tool-down ready pose, then uniform random (seed below)
iterations: 40
damping: 0.05            # lambda of J^T (J J^T + lambda^2 I)^-1
rot_weight: 0.3          # m per rad, weighting orientation against position errors
max_step: 0.5            # largest joint step per iteration (rad)
pos_tol: 0.002           # reached within 2 mm ...
rot_tol: 0.02            # ... and 0.02 rad (1.1 deg)
capsule_points: 9        # points per link capsule for the table/base collision check
seed: 0
