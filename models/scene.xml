<mujoco model="trunk18 scene">
  <include file="trunk18.xml"/>

  <statistic center="0.1 0 0.3" extent="1.0"/>

  <visual>
    <global offwidth="1920" offheight="1088" azimuth="-90" elevation="-10"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture name="groundplane" type="2d" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.5 -1 2" dir="-0.3 0.6 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" pos="0 0 -0.9" type="plane" material="groundplane" contype="0" conaffinity="0"/>
    <camera name="side" pos="0.2 -2.2 0.25" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <camera name="front" pos="2.2 0 0.25" xyaxes="0 1 0 0 0 1" fovy="45"/>
  </worldbody>
</mujoco>
