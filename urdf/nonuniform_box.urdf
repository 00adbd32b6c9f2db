<?xml version="1.0"?>
<!-- Paper object 3: a 5 kg box 0.45 x 0.45 x 0.60 m with a 10 kg cylinder (r 0.10 m, h 0.30 m)
     standing on its top at the rear-left corner (+x rear, +y left when the robot faces +x).
     One rigid body; inertia is the composite about the composite centre of mass.
     Frame origin at the centre of the box footprint. -->
<robot name="nonuniform_box">
  <link name="nonuniform_box">
    <inertial>
      <origin xyz="0.083333 0.083333 0.60"/>
      <mass value="15.0"/>
      <inertia ixx="1.061458" ixy="-0.052083" ixz="-0.1875" iyy="1.061458" iyz="-0.1875" izz="0.322917"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.30"/>
      <geometry><box size="0.45 0.45 0.60"/></geometry>
      <material name="crate"><color rgba="0.55 0.70 0.40 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.125 0.125 0.75"/>
      <geometry><cylinder radius="0.10" length="0.30"/></geometry>
      <material name="weight"><color rgba="0.35 0.35 0.38 1"/></material>
    </visual>
    <collision name="box_collision">
      <origin xyz="0 0 0.30"/>
      <geometry><box size="0.45 0.45 0.60"/></geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="1e7"/>
        <drake:mesh_resolution_hint value="0.05"/>
        <drake:hunt_crossley_dissipation value="5.0"/>
        <drake:mu_dynamic value="0.3"/>
      </drake:proximity_properties>
    </collision>
    <collision name="weight_collision">
      <origin xyz="0.125 0.125 0.75"/>
      <geometry><cylinder radius="0.10" length="0.30"/></geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="1e7"/>
        <drake:mesh_resolution_hint value="0.03"/>
        <drake:hunt_crossley_dissipation value="5.0"/>
        <drake:mu_dynamic value="0.3"/>
      </drake:proximity_properties>
    </collision>
  </link>
</robot>
