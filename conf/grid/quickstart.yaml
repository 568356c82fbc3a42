# A small grasp grid for a first run on a laptop: translation ±2 cm at 1 cm in x and y, tz fixed,
# rx, ry ±15° at 15°, rz periodic at 15°. Shape (5, 5, 1, 3, 3, 24) = 5,400 cells.
t_limits: [0.02, 0.02, 0.0]
t_step: 0.01
r_limits: [0.2617993877991494, 0.2617993877991494, 3.141592653589793]
r_step: 0.2617993877991494
