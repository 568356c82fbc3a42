<!-- A 2F-85-class parallel-jaw gripper: our own model (see README.md), not Robotiq's.

The hand body's frame is the tool (TCP) frame of docs/architecture.md: origin midway between the
pads' centres, +z the approach direction (palm towards fingertips), fingers sliding along y. The hand
has a free joint and follows the mocap body `wrist` through a soft weld, so a blocked approach stops
or pushes as an arm would. Collision bits: table 1, object 2, gripper 4 (the scene sets the first two).
-->
<mujoco model="gripper_2f85">
  <default>
    <default class="gripper">
      <geom contype="4" conaffinity="1" condim="3" friction="0.5 0.005 0.0001" rgba="0.2 0.2 0.22 1"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" mass="0" group="1" rgba="0.35 0.35 0.38 1"/>
      </default>
      <default class="pad">
        <geom type="box" size="0.011 0.004 0.019" mass="0.04" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="finger">
        <joint type="slide" range="0 0.0425" damping="20" armature="0.1" limited="true"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="wrist" mocap="true">
      <site name="wrist" size="0.004" rgba="1 0 0 0.3" group="4"/>
    </body>
    <body name="hand" childclass="gripper" gravcomp="1">
      <freejoint name="hand"/>
      <site name="tcp" size="0.003" rgba="0 1 0 1" group="4"/>
      <!-- Palm: its face 25 mm behind the pads' tops, so a box top stops the hand there. -->
      <geom name="palm" type="box" size="0.02 0.05 0.012" pos="0 0 -0.056" mass="0.8"/>
      <geom name="coupling" class="visual" type="cylinder" size="0.035 0.02" pos="0 0 -0.088"/>
      <body name="left_finger" pos="0 0.0425 0" gravcomp="1">
        <joint name="left" class="finger" axis="0 -1 0"/>
        <geom name="left_pad" class="pad" pos="0 0.004 0"/>
        <geom name="left_link" class="visual" type="box" size="0.011 0.005 0.0125" pos="0 0.009 -0.0315"/>
        <site name="left_pad" type="box" size="0.0125 0.0055 0.0205" pos="0 0.004 0" rgba="0 0 1 0.2" group="4"/>
      </body>
      <body name="right_finger" pos="0 -0.0425 0" gravcomp="1">
        <joint name="right" class="finger" axis="0 1 0"/>
        <geom name="right_pad" class="pad" pos="0 -0.004 0"/>
        <geom name="right_link" class="visual" type="box" size="0.011 0.005 0.0125" pos="0 -0.009 -0.0315"/>
        <site name="right_pad" type="box" size="0.0125 0.0055 0.0205" pos="0 -0.004 0" rgba="0 0 1 0.2" group="4"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <weld name="wrist" body1="wrist" body2="hand" solref="0.02 1"/>
  </equality>

  <!-- Position servos; the scene sets kp and the force limit from the gripper config. The rollout
       targets past the joint range, so the force limit (not the gain) sets the grip. -->
  <actuator>
    <position name="left" joint="left" kp="2000" forcerange="-40 40" ctrlrange="0 0.1"/>
    <position name="right" joint="right" kp="2000" forcerange="-40 40" ctrlrange="0 0.1"/>
  </actuator>

  <sensor>
    <touch name="left_pad" site="left_pad"/>
    <touch name="right_pad" site="right_pad"/>
  </sensor>
</mujoco>
