<?xml version="1.0"?>
<!-- SUMMIT-XL STEEL-like omnidirectional base with a compliant tactile bumper.
     Base frame R = link `base_link`: origin at the centre of the top plate, 0.50 m above the floor,
     x forward, y left, z up. The bumper face is the plane x = 0.30 (the start of the paper's ROI);
     the bumper spans y in [-0.30, 0.30] and 0.18-0.45 m above the floor.
     Planar motion: prismatic x, prismatic y, revolute yaw (a PlanarJoint cannot carry actuators).
     Actuator PD gains are set by drake_push.sim.world (kp = 0, velocity-damping kd). -->
<robot name="omni_base">
  <link name="slider_x">
    <inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="slider_y">
    <inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="base_link">
    <inertial>
      <origin xyz="-0.05 0 -0.20"/>
      <mass value="125.0"/>
      <inertia ixx="4.78" ixy="0" ixz="0" iyy="5.98" iyz="0" izz="8.52"/>
    </inertial>
    <visual>
      <origin xyz="-0.08 0 -0.19"/>
      <geometry><box size="0.56 0.58 0.38"/></geometry>
      <material name="chassis"><color rgba="0.15 0.15 0.17 1"/></material>
    </visual>
    <visual>
      <origin xyz="-0.03 0 -0.005"/>
      <geometry><box size="0.66 0.58 0.01"/></geometry>
      <material name="plate"><color rgba="0.7 0.7 0.72 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.17 0.22 -0.373" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.127" length="0.10"/></geometry>
      <material name="wheel"><color rgba="0.05 0.05 0.05 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.17 -0.22 -0.373" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.127" length="0.10"/></geometry>
      <material name="wheel"><color rgba="0.05 0.05 0.05 1"/></material>
    </visual>
    <visual>
      <origin xyz="-0.26 0.22 -0.373" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.127" length="0.10"/></geometry>
      <material name="wheel"><color rgba="0.05 0.05 0.05 1"/></material>
    </visual>
    <visual>
      <origin xyz="-0.26 -0.22 -0.373" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.127" length="0.10"/></geometry>
      <material name="wheel"><color rgba="0.05 0.05 0.05 1"/></material>
    </visual>
    <visual>
      <origin xyz="-0.10 0 0.35"/>
      <geometry><cylinder radius="0.06" length="0.70"/></geometry>
      <material name="arm"><color rgba="0.85 0.85 0.85 1"/></material>
    </visual>
    <collision name="chassis_collision">
      <origin xyz="-0.08 0 -0.19"/>
      <geometry><box size="0.56 0.60 0.38"/></geometry>
      <drake:proximity_properties>
        <drake:rigid_hydroelastic/>
        <drake:mesh_resolution_hint value="0.1"/>
        <drake:mu_dynamic value="0.3"/>
      </drake:proximity_properties>
    </collision>
  </link>
  <link name="bumper">
    <inertial><mass value="2.0"/><inertia ixx="0.07" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.06"/></inertial>
    <visual>
      <geometry><box size="0.10 0.60 0.27"/></geometry>
      <material name="skin"><color rgba="0.85 0.35 0.20 1"/></material>
    </visual>
    <collision name="bumper_collision">
      <geometry><box size="0.10 0.60 0.27"/></geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="5e6"/>
        <drake:mesh_resolution_hint value="0.05"/>
        <drake:hunt_crossley_dissipation value="5.0"/>
        <drake:mu_dynamic value="0.35"/>
      </drake:proximity_properties>
    </collision>
  </link>
  <!-- Fixed frame above the front of the base for the static arm's flange (LiDAR / camera mount). -->
  <link name="sensor_mount"/>

  <joint name="base_x" type="prismatic">
    <parent link="world"/><child link="slider_x"/>
    <origin xyz="0 0 0.50"/><axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="3000" velocity="1.0"/>
  </joint>
  <joint name="base_y" type="prismatic">
    <parent link="slider_x"/><child link="slider_y"/>
    <axis xyz="0 1 0"/>
    <limit lower="-100" upper="100" effort="3000" velocity="1.0"/>
  </joint>
  <joint name="base_yaw" type="continuous">
    <parent link="slider_y"/><child link="base_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000" velocity="1.0"/>
  </joint>
  <joint name="bumper_weld" type="fixed">
    <parent link="base_link"/><child link="bumper"/>
    <origin xyz="0.25 0 -0.185"/>
  </joint>
  <joint name="sensor_mount_weld" type="fixed">
    <parent link="base_link"/><child link="sensor_mount"/>
    <origin xyz="0.20 0 0.60"/>
  </joint>

  <transmission type="SimpleTransmission" name="base_x_tr">
    <actuator name="base_x_motor"/><joint name="base_x"/>
  </transmission>
  <transmission type="SimpleTransmission" name="base_y_tr">
    <actuator name="base_y_motor"/><joint name="base_y"/>
  </transmission>
  <transmission type="SimpleTransmission" name="base_yaw_tr">
    <actuator name="base_yaw_motor"/><joint name="base_yaw"/>
  </transmission>
</robot>
