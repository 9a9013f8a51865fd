<!-- A test "hand": five fingertips with flat box pads in a row, one hinge each (servo joints need their
     rotor armature: without it these light pads do not hold contacts in MuJoCo). Pad 0 is yawed by
     0.5 rad so a contact position in its frame differs from the world frame. -->
<mujoco model="box_pad_hand">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base">
      <geom name="base_geom" type="box" size="0.02 0.02 0.01" pos="0 0 -0.06" mass="0.2"/>
      <body name="f0_tip" pos="0 0 0" quat="0.9689124 0 0 0.2474040">
        <joint name="f0_joint" axis="0 1 0" range="-0.5 0.5" armature="0.002"/>
        <geom name="f0_pad" type="box" size="0.03 0.03 0.005" mass="0.05"/>
      </body>
      <body name="f1_tip" pos="0.15 0 0">
        <joint name="f1_joint" axis="0 1 0" range="-0.5 0.5" armature="0.002"/>
        <geom name="f1_pad" type="box" size="0.02 0.02 0.005" mass="0.05"/>
      </body>
      <body name="f2_tip" pos="0.30 0 0">
        <joint name="f2_joint" axis="0 1 0" range="-0.5 0.5" armature="0.002"/>
        <geom name="f2_pad" type="box" size="0.02 0.02 0.005" mass="0.05"/>
      </body>
      <body name="f3_tip" pos="0.45 0 0">
        <joint name="f3_joint" axis="0 1 0" range="-0.5 0.5" armature="0.002"/>
        <geom name="f3_pad" type="box" size="0.02 0.02 0.005" mass="0.05"/>
      </body>
      <body name="f4_tip" pos="0.60 0 0">
        <joint name="f4_joint" axis="0 1 0" range="-0.5 0.5" armature="0.002"/>
        <geom name="f4_pad" type="box" size="0.02 0.02 0.005" mass="0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="f0_joint" kp="50" kv="1"/>
    <position joint="f1_joint" kp="50" kv="1"/>
    <position joint="f2_joint" kp="50" kv="1"/>
    <position joint="f3_joint" kp="50" kv="1"/>
    <position joint="f4_joint" kp="50" kv="1"/>
  </actuator>
</mujoco>
