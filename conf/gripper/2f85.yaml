# 2F-85-class parallel-jaw gripper (our own model, assets/gripper_2f85.xml): 85 mm stroke, 22 mm pads.
# grip_force: each finger's servo force limit (N); the 2F-85 grips with 20-235 N, 40 N holds the
# heaviest default object (1.13 kg bleach bottle needs > 11 N per pad at friction 0.5).
name: 2f85
grip_force: 40.0
kp: 2000.0           # finger servo gain (N/m)
weld_timeconst: 0.02 # time constant (s) of the weld that pulls the hand to the wrist target
