<?xml version="1.0"?>
<!-- Paper object 1: 20 kg box, 0.40 x 0.40 x 0.80 m. Frame origin at the centre of its footprint. -->
<robot name="box">
  <link name="box">
    <inertial>
      <origin xyz="0 0 0.40"/>
      <mass value="20.0"/>
      <inertia ixx="1.333333" ixy="0" ixz="0" iyy="1.333333" iyz="0" izz="0.533333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.40"/>
      <geometry><box size="0.40 0.40 0.80"/></geometry>
      <material name="cardboard"><color rgba="0.76 0.60 0.42 1"/></material>
    </visual>
    <collision name="box_collision">
      <origin xyz="0 0 0.40"/>
      <geometry><box size="0.40 0.40 0.80"/></geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="1e7"/>
        <drake:mesh_resolution_hint value="0.05"/>
        <drake:hunt_crossley_dissipation value="5.0"/>
        <drake:mu_dynamic value="0.3"/>
      </drake:proximity_properties>
    </collision>
  </link>
</robot>
