<!-- A UR5e-class arm on a box-shaped mobile base, beside a table: our own model (see README_ur5e.md),
not Universal Robots' meshes.

Frames. World z = 0 is the floor. The arm follows the published UR5e DH table (a, d, alpha):
each body's frame is DH frame i-1, its hinge turns about local z, and the child sits at (a_i, 0, d_i)
turned by Rx(alpha_i). `flange` is DH frame 6 (tool flange, z out of the flange); `tcp` is the
tool (TCP) frame of docs/architecture.md for a 2F-85-class gripper, 0.15 m beyond the flange, +z the
approach direction, fingers closing along y. The base moves in the plane (slides x, y, hinge yaw);
its origin is the centre of its footprint on the floor. The `object` site marks where the object
frame sits on the table top; the IK task places the object there.

Collision geometry is primitive and only used analytically by the IK task (capsules of the links
against the table and base boxes), so every geom has contype = conaffinity = 0.
-->
<mujoco model="ur5e_base">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="link">
      <geom type="capsule" rgba="0.6 0.65 0.7 1"/>
    </default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1" range="-6.283185307179586 6.283185307179586" damping="1"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.05" rgba="0.9 0.9 0.9 1"/>
    <!-- Table: 0.80 x 1.20 m top at 0.72 m, treated as solid to the floor (legs and apron). -->
    <geom name="table" type="box" size="0.4 0.6 0.36" pos="0.25 0 0.36" rgba="0.75 0.6 0.45 1"/>
    <site name="object" pos="0 0 0.72" size="0.01" rgba="1 0.5 0 1"/>

    <body name="base">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_y" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1"/>
      <!-- A compact indoor mobile base, 0.70 x 0.56 m footprint, 0.40 m tall. -->
      <geom name="base" type="box" size="0.35 0.28 0.2" pos="0 0 0.2" rgba="0.25 0.25 0.3 1"/>
      <site name="mount" pos="0.2 0 0.4" size="0.01"/>

      <body name="shoulder_link" pos="0.2 0 0.4" childclass="arm">
        <joint name="shoulder_pan"/>
        <geom name="shoulder" class="link" fromto="0 0 0 0 0 0.1625" size="0.06"/>
        <body name="upper_arm_link" pos="0 0 0.1625" quat="0.7071067811865476 0.7071067811865476 0 0">
          <joint name="shoulder_lift"/>
          <geom name="upper_arm" class="link" fromto="0 0 0 -0.425 0 0" size="0.06"/>
          <body name="forearm_link" pos="-0.425 0 0">
            <joint name="elbow" range="-3.141592653589793 3.141592653589793"/>
            <geom name="forearm" class="link" fromto="0 0 0 -0.3922 0 0" size="0.045"/>
            <body name="wrist_1_link" pos="-0.3922 0 0">
              <joint name="wrist_1"/>
              <geom name="wrist_1" class="link" fromto="0 0 0 0 0 0.1333" size="0.045"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.7071067811865476 0.7071067811865476 0 0">
                <joint name="wrist_2"/>
                <geom name="wrist_2" class="link" fromto="0 0 0 0 0 0.0997" size="0.045"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="0.7071067811865476 -0.7071067811865476 0 0">
                  <joint name="wrist_3"/>
                  <site name="flange" pos="0 0 0.0996" size="0.01"/>
                  <!-- Flange, coupling and gripper body up to 15 mm above the TCP; the fingers,
                       which straddle the object, are not part of the collision check. -->
                  <geom name="gripper" class="link" fromto="0 0 0 0 0 0.1846" size="0.05" rgba="0.2 0.2 0.22 1"/>
                  <site name="tcp" pos="0 0 0.2496" size="0.008" rgba="0 1 0 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
