<?xml version="1.0"?>
<!-- Paper object 2: 25 kg cylinder, radius 0.25 m, height 0.70 m. Frame origin at the centre of its base. -->
<robot name="cylinder">
  <link name="cylinder">
    <inertial>
      <origin xyz="0 0 0.35"/>
      <mass value="25.0"/>
      <inertia ixx="1.411458" ixy="0" ixz="0" iyy="1.411458" iyz="0" izz="0.78125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.35"/>
      <geometry><cylinder radius="0.25" length="0.70"/></geometry>
      <material name="drum"><color rgba="0.25 0.45 0.70 1"/></material>
    </visual>
    <!-- Two stacked collision cylinders: a coarse foot carries the floor contact cheaply, a fine
         upper part (facets under 2 cm) gives the bumper a round, point-like contact. -->
    <collision name="foot_collision">
      <origin xyz="0 0 0.080"/>
      <geometry><cylinder radius="0.25" length="0.160"/></geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="1e7"/>
        <drake:mesh_resolution_hint value="0.1"/>
        <drake:hunt_crossley_dissipation value="5.0"/>
        <drake:mu_dynamic value="0.3"/>
      </drake:proximity_properties>
    </collision>
    <collision name="side_collision">
      <origin xyz="0 0 0.430"/>
      <geometry><cylinder radius="0.25" length="0.540"/></geometry>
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
