<?xml version="1.0"?>
<!--
  Crazyflie 2.x quadrotor in X configuration, written for herdctl from the figures in docs/facts.md section 3.

  Frame: x forward, y left, z up; the origin is the centre of mass.
  - mass 0.027 kg; principal inertia Ixx = Iyy = 1.4e-5, Izz = 2.17e-5 kg m^2 (docs/facts.md section 3)
  - arm 0.0397 m from the centre to each motor, the arms at +-45 degrees to x: rotors at (+-0.028072, +-0.028072)
  - rotors are the visuals named rotor_<index>_<ccw|cw>; herdctl.world.pybullet.model reads their positions
    and spin directions from here. ccw: spins counter-clockwise seen from above, so its drag torque on the
    body points down (-z). Diagonal rotors spin the same way, so their drag torques cancel in hover.
    Index order: 0 front-right, 1 back-right, 2 back-left, 3 front-left (the Crazyflie's M1..M4).
  - collision: one cylinder enclosing the frame and the rotor discs: radius = arm + rotor radius
    (0.0397 + 0.023 m), height 0.03 m (frame, motors and battery). A single link keeps the pybullet body
    cheap to step; rotors are not separate links.
  Load with pybullet's URDF_USE_INERTIA_FROM_FILE flag, otherwise pybullet recomputes the inertia from the
  collision cylinder.
-->
<robot name="cf2x">
  <material name="frame_grey"><color rgba="0.3 0.3 0.3 1"/></material>
  <material name="rotor_ccw_blue"><color rgba="0.2 0.4 0.9 0.8"/></material>
  <material name="rotor_cw_red"><color rgba="0.9 0.3 0.2 0.8"/></material>

  <link name="body">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.027"/>
      <inertia ixx="1.4e-5" ixy="0" ixz="0" iyy="1.4e-5" iyz="0" izz="2.17e-5"/>
    </inertial>

    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0627" length="0.03"/></geometry>
    </collision>

    <!-- frame: the two diagonal arms and the battery-board stack -->
    <visual name="arm_front_right_back_left">
      <origin xyz="0 0 0" rpy="0 0 -0.785398"/>
      <geometry><box size="0.0794 0.006 0.004"/></geometry>
      <material name="frame_grey"/>
    </visual>
    <visual name="arm_front_left_back_right">
      <origin xyz="0 0 0" rpy="0 0 0.785398"/>
      <geometry><box size="0.0794 0.006 0.004"/></geometry>
      <material name="frame_grey"/>
    </visual>
    <visual name="board">
      <origin xyz="0 0 0.004" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.008"/></geometry>
      <material name="frame_grey"/>
    </visual>

    <!-- rotor discs: radius 0.023 m (45-46 mm propellers), at the motor positions -->
    <visual name="rotor_0_ccw">
      <origin xyz="0.028072 -0.028072 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.023" length="0.002"/></geometry>
      <material name="rotor_ccw_blue"/>
    </visual>
    <visual name="rotor_1_cw">
      <origin xyz="-0.028072 -0.028072 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.023" length="0.002"/></geometry>
      <material name="rotor_cw_red"/>
    </visual>
    <visual name="rotor_2_ccw">
      <origin xyz="-0.028072 0.028072 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.023" length="0.002"/></geometry>
      <material name="rotor_ccw_blue"/>
    </visual>
    <visual name="rotor_3_cw">
      <origin xyz="0.028072 0.028072 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.023" length="0.002"/></geometry>
      <material name="rotor_cw_red"/>
    </visual>
  </link>
</robot>
