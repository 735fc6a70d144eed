<?xml version="1.0"?>
<!-- UR10e written for this project from Universal Robots' public DH parameters (a, d, alpha),
     link masses and centres of mass, and the joint limits of the UR10e user manual.
     Frames: base_link is the controller's base frame (the frame of RTDE actual_TCP_pose).
     Each link frame is the DH frame of the previous joint after that joint's rotation, so
     every joint rotates about its local z. tool0 is the flange; tcp is the tool centre point
     of the gripper, 0.15 m beyond the flange. Collision shapes are capsules (radius, length
     along local z); models/mjcf/ur10e.xml has the same capsules as fromto segments.
     Inertias are diagonal approximations of the published tensors.
     Units: m, kg, rad, rad/s, N m. Elbow range is limited to +-pi (the arm folds into itself
     beyond it); the other joints have the manual's +-2 pi. -->
<robot name="ur10e">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.0061" ixy="0" ixz="0" iyy="0.0061" iyz="0" izz="0.0102"/>
    </inertial>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0.021 -0.027 0.1807" rpy="0 0 0"/>
      <mass value="7.369"/>
      <inertia ixx="0.03408" ixy="0" ixz="0" iyy="0.03529" iyz="0" izz="0.02156"/>
    </inertial>
    <collision name="shoulder">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><capsule radius="0.08" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2327 0 0.158" rpy="0 0 0"/>
      <mass value="13.051"/>
      <inertia ixx="0.02814" ixy="0" ixz="0" iyy="0.77068" iyz="0" izz="0.76943"/>
    </inertial>
    <collision name="upper_arm">
      <origin xyz="-0.30635 0 0.176" rpy="0 -1.5707963267948966 0"/>
      <geometry><capsule radius="0.065" length="0.6127"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.33155 0 0.068" rpy="0 0 0"/>
      <mass value="3.989"/>
      <inertia ixx="0.01014" ixy="0" ixz="0" iyy="0.30928" iyz="0" izz="0.30646"/>
    </inertial>
    <collision name="forearm">
      <origin xyz="-0.285775 0 0.039" rpy="0 -1.5707963267948966 0"/>
      <geometry><capsule radius="0.05" length="0.57155"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.018 0.18115" rpy="0 0 0"/>
      <mass value="2.1"/>
      <inertia ixx="0.00296" ixy="0" ixz="0" iyy="0.00222" iyz="0" izz="0.00258"/>
    </inertial>
    <collision name="wrist_1">
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><capsule radius="0.045" length="0.15"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.018 0.11285" rpy="0 0 0"/>
      <mass value="1.98"/>
      <inertia ixx="0.00296" ixy="0" ixz="0" iyy="0.00222" iyz="0" izz="0.00258"/>
    </inertial>
    <collision name="wrist_2">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><capsule radius="0.045" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.09055" rpy="0 0 0"/>
      <mass value="0.615"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.00041" iyz="0" izz="0.00034"/>
    </inertial>
    <collision name="wrist_3">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><capsule radius="0.04" length="0.09"/></geometry>
    </collision>
  </link>
  <link name="tool0">
    <collision name="tool">
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><capsule radius="0.035" length="0.11"/></geometry>
    </collision>
  </link>
  <link name="tcp">
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="2.0944" effort="330"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1807" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="2.0944" effort="330"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.6127 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.1416" effort="150"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.57155 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416" effort="54"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.17415" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416" effort="54"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.11985" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416" effort="54"/>
  </joint>
  <joint name="flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.11655" rpy="0 0 0"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="tool0"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
</robot>
