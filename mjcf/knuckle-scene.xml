<mujoco model="knuckle boom excavator scene">
  <include file="knuckle-boom.xml"/>

  <statistic center="2.2 0 2.4" extent="4.5"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <!-- offwidth/offheight: the largest picture allowed; the renderer makes its offscreen
         buffer the size of the picture asked for (llvmpipe's memory grows with it).
         offsamples: antialiasing. llvmpipe (OSMesa) does 4x for any value above 0 (1, 2 and 4
         give the same picture); 0 turns it off: jagged edges on the boom, rods and path lines,
         about 7 MB less peak memory at 640x480. -->
    <global azimuth="90" elevation="-12" offwidth="1280" offheight="960"/>
    <quality offsamples="2" shadowsize="1024"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="256" height="1536"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="2 -4 8" dir="-0.2 0.4 -1" directional="true"/>
    <!-- floor: conaffinity 1 only, so it touches exactly the bucket's collision geoms (contype 1) -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="1"/>
    <!-- side view looking along +y, slightly elevated; frames the front over its full range -->
    <camera name="overview" pos="2.3 -8.8 4.1" xyaxes="1 0 0 0 0.139 0.990"/>
  </worldbody>
</mujoco>
