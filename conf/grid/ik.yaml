# Default IK grid: translation ±30 cm at 10 cm; all rotations periodic at π/8.
# Shape (7, 7, 7, 16, 16, 16) = 1,404,928 cells.
t_limits: [0.3, 0.3, 0.3]
t_step: 0.1
r_limits: [3.141592653589793, 3.141592653589793, 3.141592653589793]
r_step: 0.39269908169872414
