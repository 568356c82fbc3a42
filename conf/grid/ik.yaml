# Default IK grid: translation ±30 cm at 10 cm; rx and rz periodic at π/8, ry over its whole range
# [-π/2, π/2] at π/8 (extrinsic 'xyz' Euler angles: no error has a larger |ry|).
# Shape (7, 7, 7, 16, 9, 16) = 790,272 cells.
t_limits: [0.3, 0.3, 0.3]
t_step: 0.1
r_limits: [3.141592653589793, 1.5707963267948966, 3.141592653589793]
r_step: 0.39269908169872414
