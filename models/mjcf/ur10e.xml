<!-- UR10e for MuJoCo 3.17, written for this project from the same parameters as
     models/urdf/ur10e.urdf (DH frames, masses, centres of mass, joint limits, capsules);
     the kinematics crate checks that both give the same forward kinematics.
     Actuators are velocity servos (as the RTDE speedj interface): ctrl is the joint
     velocity in rad/s, limited to the joint's maximum speed, with the manual's torques.
     Every arm body has gravcomp="1": the UR controller compensates gravity itself, so
     a velocity command is tracked without droop (the plant scales the compensation to
     model a mass mismatch).
     The physics step is 1 ms, half the 2 ms control period (the plant and the twin take
     two steps per command): at 2 ms the coupled velocity servos ring when every joint
     accelerates at once (a 0.08 rad/s step overshot to 0.58 rad/s at wrist 2 and
     the wrists then chattered at the step rate), at 1 ms they track within 0.01 rad/s.
     The forcerange torques are not applied by MuJoCo's clamp: the plant and the twin
     load this model through CellIndex, which turns the clamp off and limits each
     command to what the torque allows instead (a clamped servo loses its implicit
     damping and a saturated wrist chattered at the step rate; see CellIndex::servo).
     The robot's base frame is the model's world frame. -->
<mujoco model="ur10e">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <default>
    <default class="ur10e">
      <joint axis="0 0 1" armature="0.1" damping="1"/>
      <geom type="capsule" group="3" rgba="0.62 0.65 0.7 1" contype="1" conaffinity="1"/>
      <site size="0.01" group="4" rgba="0 0.9 0 1"/>
    </default>
  </default>
  <worldbody>
    <body name="base_link" childclass="ur10e">
      <inertial pos="0 0 0.04" mass="4" diaginertia="0.0061 0.0061 0.0102"/>
      <geom name="base" type="cylinder" pos="0 0 0.045" size="0.095 0.045" contype="0" conaffinity="0" rgba="0.2 0.2 0.25 1"/>
      <body name="shoulder_link" gravcomp="1" pos="0 0 0">
        <inertial pos="0.021 -0.027 0.1807" mass="7.369" diaginertia="0.03408 0.03529 0.02156"/>
        <joint name="shoulder_pan_joint" range="-6.283185307179586 6.283185307179586"/>
        <geom name="shoulder" fromto="0 0 0.1 0 0 0.2" size="0.08"/>
        <body name="upper_arm_link" gravcomp="1" pos="0 0 0.1807" quat="0.7071067811865476 0.7071067811865475 0 0">
          <inertial pos="-0.2327 0 0.158" mass="13.051" diaginertia="0.02814 0.77068 0.76943"/>
          <joint name="shoulder_lift_joint" range="-6.283185307179586 6.283185307179586"/>
          <geom name="upper_arm" fromto="0 0 0.176 -0.6127 0 0.176" size="0.065"/>
          <body name="forearm_link" gravcomp="1" pos="-0.6127 0 0">
            <inertial pos="-0.33155 0 0.068" mass="3.989" diaginertia="0.01014 0.30928 0.30646"/>
            <joint name="elbow_joint" range="-3.141592653589793 3.141592653589793"/>
            <geom name="forearm" fromto="0 0 0.039 -0.57155 0 0.039" size="0.05"/>
            <body name="wrist_1_link" gravcomp="1" pos="-0.57155 0 0">
              <inertial pos="0 -0.018 0.18115" mass="2.1" diaginertia="0.00296 0.00222 0.00258"/>
              <joint name="wrist_1_joint" range="-6.283185307179586 6.283185307179586"/>
              <geom name="wrist_1" fromto="0 0 0 0 0 0.15" size="0.045"/>
              <body name="wrist_2_link" gravcomp="1" pos="0 0 0.17415" quat="0.7071067811865476 0.7071067811865475 0 0">
                <inertial pos="0 0.018 0.11285" mass="1.98" diaginertia="0.00296 0.00222 0.00258"/>
                <joint name="wrist_2_joint" range="-6.283185307179586 6.283185307179586"/>
                <geom name="wrist_2" fromto="0 0 0 0 0 0.1" size="0.045"/>
                <body name="wrist_3_link" gravcomp="1" pos="0 0 0.11985" quat="0.7071067811865476 -0.7071067811865475 0 0">
                  <inertial pos="0 0 0.09055" mass="0.615" diaginertia="0.0004 0.00041 0.00034"/>
                  <joint name="wrist_3_joint" range="-6.283185307179586 6.283185307179586"/>
                  <geom name="wrist_3" fromto="0 0 0 0 0 0.09" size="0.04"/>
                  <body name="tool0" gravcomp="1" pos="0 0 0.11655">
                    <geom name="tool" fromto="0 0 0 0 0 0.11" size="0.035" rgba="0.3 0.3 0.9 1"/>
                    <site name="tool0" pos="0 0 0"/>
                    <site name="tcp" pos="0 0 0.15"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="shoulder_pan" joint="shoulder_pan_joint" kv="5000" ctrlrange="-2.0944 2.0944" forcerange="-330 330"/>
    <velocity name="shoulder_lift" joint="shoulder_lift_joint" kv="5000" ctrlrange="-2.0944 2.0944" forcerange="-330 330"/>
    <velocity name="elbow" joint="elbow_joint" kv="3000" ctrlrange="-3.1416 3.1416" forcerange="-150 150"/>
    <velocity name="wrist_1" joint="wrist_1_joint" kv="800" ctrlrange="-3.1416 3.1416" forcerange="-54 54"/>
    <velocity name="wrist_2" joint="wrist_2_joint" kv="800" ctrlrange="-3.1416 3.1416" forcerange="-54 54"/>
    <velocity name="wrist_3" joint="wrist_3_joint" kv="800" ctrlrange="-3.1416 3.1416" forcerange="-54 54"/>
  </actuator>
</mujoco>
