# Default grasp grid: translation ±3 cm at 1 cm; rx, ry ±60° at 15°; rz periodic at 15°.
# Shape (7, 7, 7, 9, 9, 24) = 666,792 cells.
t_limits: [0.03, 0.03, 0.03]
t_step: 0.01
r_limits: [1.0471975511965976, 1.0471975511965976, 3.141592653589793]
r_step: 0.2617993877991494
