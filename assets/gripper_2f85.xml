<!-- A 2F-85-class parallel-jaw gripper on an arm's wrist: our own model (see README.md), not Robotiq's.

The hand body's frame is the tool (TCP) frame of docs/architecture.md: origin midway between the
pads' centres, +z the approach direction (palm towards fingertips), fingers sliding along y.

The mocap body `wrist` is the arm's commanded tool pose. The hand is a free body held to it by six
position servos on the site `tcp`, measured against the commanded frame (site transmissions with
`refsite`): three forces along and three torques about the commanded tool axes. The arm's
Cartesian stiffness and damping, and its force and torque limits, are their gains and force
ranges, set by the scene from the gripper config (`scene.build_spec`); the hand's inertial is the
hand plus the arm's reflected mass and inertia at the tool. (A joint chain hung from the mocap
would be teleported by it: MuJoCo gives a mocap body no velocity, so friction would not see the
hand move.)

The fingers are coupled as the 2F-85 linkage couples them: an equality keeps their travels equal,
and one servo drives the tendon `grip` (the sum of both travels, i.e. how far the pads have closed),
so both pads press with the servo's force. Collision bits: table 1, object 2, gripper 4, pad bumps 8;
the bumps meet the object only through the explicit contact pairs the scene adds.
-->
<mujoco model="gripper_2f85">
  <default>
    <default class="gripper">
      <geom contype="4" conaffinity="1" condim="3" friction="0.5 0.005 0.0001" rgba="0.2 0.2 0.22 1"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" mass="0" group="1" rgba="0.35 0.35 0.38 1"/>
      </default>
      <default class="pad">
        <geom type="box" size="0.011 0.004 0.019" mass="0.04" contype="0" conaffinity="0" group="1" rgba="0.1 0.1 0.1 1"/>
      </default>
      <!-- The pad's contact surface: four rubber bumps (radius 4 mm, the pad's half thickness) at
           its corners, so every backend sees four contact points per pad and the grip resists
           turning; MJX's box-mesh collision returns one misplaced point for a pad flat on a face. -->
      <default class="bump">
        <geom type="sphere" size="0.004" mass="0" contype="8" conaffinity="1" group="3" rgba="0.1 0.1 0.1 1"/>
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
      <!-- The hand (0.88 kg) plus 2 kg and 0.02 kg m^2 of the arm's reflected mass and inertia. -->
      <inertial pos="0 0 -0.05" mass="2.8" diaginertia="0.02 0.02 0.02"/>
      <site name="tcp" size="0.003" rgba="0 1 0 1" group="4"/>
      <!-- Palm: its face 25 mm behind the pads' tops, so a box top stops the hand there. -->
      <geom name="palm" type="box" size="0.02 0.05 0.012" pos="0 0 -0.056"/>
      <geom name="coupling" class="visual" type="cylinder" size="0.035 0.02" pos="0 0 -0.088"/>
      <body name="left_finger" pos="0 0.0425 0" gravcomp="1">
        <joint name="left" class="finger" axis="0 -1 0"/>
        <geom name="left_pad" class="pad" pos="0 0.004 0"/>
        <geom name="left_bump_0" class="bump" pos="-0.007 0.004 -0.015"/>
        <geom name="left_bump_1" class="bump" pos="0.007 0.004 -0.015"/>
        <geom name="left_bump_2" class="bump" pos="-0.007 0.004 0.015"/>
        <geom name="left_bump_3" class="bump" pos="0.007 0.004 0.015"/>
        <geom name="left_link" class="visual" type="box" size="0.011 0.005 0.0125" pos="0 0.009 -0.0315"/>
        <site name="left_pad" type="box" size="0.0125 0.0055 0.0205" pos="0 0.004 0" rgba="0 0 1 0.2" group="4"/>
      </body>
      <body name="right_finger" pos="0 -0.0425 0" gravcomp="1">
        <joint name="right" class="finger" axis="0 1 0"/>
        <geom name="right_pad" class="pad" pos="0 -0.004 0"/>
        <geom name="right_bump_0" class="bump" pos="-0.007 -0.004 -0.015"/>
        <geom name="right_bump_1" class="bump" pos="0.007 -0.004 -0.015"/>
        <geom name="right_bump_2" class="bump" pos="-0.007 -0.004 0.015"/>
        <geom name="right_bump_3" class="bump" pos="0.007 -0.004 0.015"/>
        <geom name="right_link" class="visual" type="box" size="0.011 0.005 0.0125" pos="0 -0.009 -0.0315"/>
        <site name="right_pad" type="box" size="0.0125 0.0055 0.0205" pos="0 -0.004 0" rgba="0 0 1 0.2" group="4"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="grip">
      <joint joint="left" coef="1"/>
      <joint joint="right" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <joint name="coupling" joint1="left" joint2="right" polycoef="0 1 0 0 0" solref="0.008 1"/>
  </equality>

  <!-- Position servos; the scene sets gains and force ranges from the gripper config. The wrist
       servos hold the tool at the commanded frame (ctrl 0): the mocap carries the commanded pose. The grip
       servo's target ramps past the end of travel, so its force limit (not the gain) sets the grip. -->
  <actuator>
    <position name="arm_x" site="tcp" refsite="wrist" gear="1 0 0 0 0 0"/>
    <position name="arm_y" site="tcp" refsite="wrist" gear="0 1 0 0 0 0"/>
    <position name="arm_z" site="tcp" refsite="wrist" gear="0 0 1 0 0 0"/>
    <position name="arm_rx" site="tcp" refsite="wrist" gear="0 0 0 1 0 0"/>
    <position name="arm_ry" site="tcp" refsite="wrist" gear="0 0 0 0 1 0"/>
    <position name="arm_rz" site="tcp" refsite="wrist" gear="0 0 0 0 0 1"/>
    <position name="grip" tendon="grip" ctrlrange="0 0.2"/>
  </actuator>

  <sensor>
    <touch name="left_pad" site="left_pad"/>
    <touch name="right_pad" site="right_pad"/>
  </sensor>
</mujoco>
