<!-- The paper's cell: a UR10e on a table with one pick location and three place
     locations, a TurtleBot3 Burger that the operator may put in the task area, and the
     operator's hand. The TurtleBot and the hand are mocap bodies: the mocap stream (or a
     scenario) moves them.

     World frame = the robot's base frame: origin at the centre of the base flange on the
     table top, z up. The table top is the plane z = 0; the floor is at z = -0.75.

     Sizes: TurtleBot3 Burger 138 x 178 x 192 mm, modelled as its footprint cylinder
     (radius 0.1 m, navigation radius) of height 0.192 m. The hand is a 6 cm sphere. -->
<mujoco model="hrc_cell">
  <include file="ur10e.xml"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <worldbody>
    <light name="top" pos="0 0 2.5" dir="0 0 -1" directional="true"/>
    <!-- The camera of the rendered pictures (hrc predict, option render): from beyond the
         task area, towards the robot, the whole table in view. -->
    <camera name="overview" pos="-1.75 -1.6 1.3" xyaxes="0.7761 -0.6306 0 0.2969 0.3654 0.8823" fovy="50"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.05" rgba="0.3 0.32 0.35 1"/>
    <body name="table">
      <geom name="table_top" type="box" pos="-0.45 0 -0.02" size="0.75 0.65 0.02" rgba="0.55 0.42 0.3 1"/>
      <geom name="table_leg_1" type="box" pos="0.25 0.6 -0.385" size="0.03 0.03 0.345" rgba="0.45 0.33 0.22 1"/>
      <geom name="table_leg_2" type="box" pos="0.25 -0.6 -0.385" size="0.03 0.03 0.345" rgba="0.45 0.33 0.22 1"/>
      <geom name="table_leg_3" type="box" pos="-1.15 0.6 -0.385" size="0.03 0.03 0.345" rgba="0.45 0.33 0.22 1"/>
      <geom name="table_leg_4" type="box" pos="-1.15 -0.6 -0.385" size="0.03 0.03 0.345" rgba="0.45 0.33 0.22 1"/>
    </body>

    <!-- Tool centre point targets, 0.10 m above the table top. -->
    <site name="pick" pos="-0.60 -0.40 0.10" size="0.02" rgba="0.1 0.6 0.1 0.6"/>
    <site name="place_1" pos="-0.75 0.15 0.10" size="0.02" rgba="0.1 0.1 0.7 0.6"/>
    <site name="place_2" pos="-0.55 0.45 0.10" size="0.02" rgba="0.1 0.1 0.7 0.6"/>
    <site name="place_3" pos="-0.95 -0.15 0.10" size="0.02" rgba="0.1 0.1 0.7 0.6"/>

    <body name="turtlebot" mocap="true" pos="-1.05 0.55 0.096">
      <geom name="turtlebot" type="cylinder" size="0.1 0.096" contype="2" conaffinity="1" rgba="0.15 0.15 0.15 1"/>
    </body>
    <body name="operator_hand" mocap="true" pos="-1.35 0.9 0.30">
      <geom name="operator_hand" type="sphere" size="0.06" contype="2" conaffinity="1" rgba="0.9 0.7 0.55 1"/>
    </body>
  </worldbody>

  <keyframe>
    <!-- Tool above the pick area, elbow up. -->
    <key name="home" qpos="0 -1.9 1.9 -1.5708 -1.5708 0"
         mpos="-1.05 0.55 0.096 -1.35 0.9 0.30" mquat="1 0 0 0 1 0 0 0"/>
  </keyframe>
</mujoco>
