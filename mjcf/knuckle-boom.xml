<mujoco model="knuckle boom excavator">
  <!--
    imstwin's second machine: the 5-8 t front of excavator.xml with a two-piece boom. The boom
    is split at its knee into a lower section (`boom_lower`, hinge `lift`, driven from the base
    as excavator.xml's boom) and an upper section (`boom_upper`, hinge `knuckle` at the knee,
    driven by its own adjusting cylinder on top of the knee), followed by the stick (`crowd`)
    and the bucket on its four-bar (`curl`). Four actuated joints, named otherwise than the
    shipped machine's, in the order lift, knuckle, crowd, curl (neither the shipped order nor
    the alphabetical one): the machine every command must run by the MJCF's names alone.
    At qpos = 0 the geometry is excavator.xml's home pose, pin for pin.

    Joint signs (every joint angle grows when its cylinder extends):
      lift    axis -y : q > 0 raises the lower boom      (lift cylinder extends)
      knuckle axis +y : q > 0 folds the upper boom down  (knuckle cylinder extends)
      crowd   axis +y : q > 0 crowds the stick in        (crowd cylinder extends)
      curl    axis +y : q > 0 curls the bucket           (curl cylinder extends)
    Dimensions and their basis: README.md in this folder ("The knuckle-boom machine").
  -->
  <compiler angle="radian" autolimits="true"/>

  <size njmax="80" nconmax="20"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81">
    <flag energy="enable"/>
  </option>

  <default>
    <default class="excavator">
      <joint type="hinge" armature="0" limited="true"/>
      <geom material="yellow"/>
      <site group="4" rgba="1 0.2 0.2 1" size="0.025"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="collision">
        <!-- only bucket-floor contacts: bucket contype 1 meets the floor's conaffinity 1 -->
        <geom contype="1" conaffinity="0" group="3" condim="3" friction="0.8 0.005 0.0001" rgba="0.6 0.2 0.2 0.5"/>
      </default>
      <!-- damping stands for pin (bearing) friction, N m s/rad; range a few deg wider than the stroke allows -->
      <default class="lift_joint">
        <joint axis="0 -1 0" range="-0.7854 0.925" damping="150"/>
      </default>
      <!-- the knuckle's stroke spans about -27 .. +27 deg; its pin carries a smaller bearing -->
      <default class="knuckle_joint">
        <joint axis="0 1 0" range="-0.52 0.52" damping="120"/>
      </default>
      <default class="crowd_joint">
        <joint axis="0 1 0" range="-1.1345 0.9599" damping="100"/>
      </default>
      <default class="curl_joint">
        <joint axis="0 1 0" range="-1.1519 1.9548" damping="50"/>
      </default>
      <!-- passive joints of the four-bar bucket linkage: no limit (the loop and the cylinder
           stops bound them), light pin friction -->
      <default class="linkage_joint">
        <joint axis="0 1 0" limited="false" damping="5"/>
      </default>
      <default class="pin">
        <site type="sphere" size="0.03" rgba="1 0.2 0.2 1"/>
      </default>
      <default class="pivot">
        <site type="sphere" size="0.04" rgba="0.2 0.4 1 1"/>
      </default>
      <default class="cylinder">
        <!-- end stop: a stiffer limit than the default 0.02 s, so that 28 MPa on the full
             bore pushes the bucket cylinder at most about 2 mm past its stop (0.02 s: 20 mm) -->
        <tendon limited="true" solreflimit="0.005 1" rgba="0.82 0.84 0.88 1"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="yellow" rgba="0.95 0.68 0.08 1" specular="0.3" shininess="0.3"/>
    <material name="steel_dark" rgba="0.22 0.22 0.24 1" specular="0.3" shininess="0.3"/>
    <material name="bucket_steel" rgba="0.30 0.30 0.32 1" specular="0.4" shininess="0.4"/>
    <material name="track" rgba="0.08 0.08 0.08 1" specular="0.1"/>
    <material name="glass" rgba="0.35 0.50 0.60 0.55" specular="0.8" shininess="0.8"/>
    <material name="pin" rgba="0.70 0.70 0.74 1" specular="0.6" shininess="0.6"/>
    <!-- bucket side plates: prisms of the bucket profile (lip, top/back, back, knee, tip), 12 mm thick -->
    <mesh name="bucket_side_left" vertex="-0.15 0.338 -0.201 0.415 0.338 0.102 0.602 0.338 -0.187 0.564 0.338 -0.512 0.34 0.338 -0.745 -0.15 0.35 -0.201 0.415 0.35 0.102 0.602 0.35 -0.187 0.564 0.35 -0.512 0.34 0.35 -0.745"/>
    <mesh name="bucket_side_right" vertex="-0.15 -0.35 -0.201 0.415 -0.35 0.102 0.602 -0.35 -0.187 0.564 -0.35 -0.512 0.34 -0.35 -0.745 -0.15 -0.338 -0.201 0.415 -0.338 0.102 0.602 -0.338 -0.187 0.564 -0.338 -0.512 0.34 -0.338 -0.745"/>
  </asset>

  <worldbody>
    <!-- Upper structure and undercarriage, welded to the world: swing locked, no DOF. -->
    <body name="base" childclass="excavator">
      <inertial pos="-0.3 0 0.8" mass="5000" diaginertia="1700 2900 3300"/>
      <geom class="visual" type="box" pos="0 0.75 0.28" size="1.30 0.20 0.28" material="track"/>
      <geom class="visual" type="box" pos="0 -0.75 0.28" size="1.30 0.20 0.28" material="track"/>
      <geom class="visual" type="box" pos="0 0 0.36" size="0.70 0.55 0.14" material="steel_dark"/>
      <geom class="visual" type="cylinder" pos="0 0 0.56" size="0.55 0.06" material="steel_dark"/>
      <geom class="visual" type="box" pos="-0.25 0 0.785" size="1.00 0.95 0.165"/>
      <geom class="visual" type="box" pos="-1.10 0 1.175" size="0.25 0.95 0.225"/>
      <geom class="visual" type="box" pos="-0.60 -0.40 1.15" size="0.25 0.55 0.20"/>
      <geom class="visual" type="box" pos="-0.05 0.575 1.75" size="0.50 0.375 0.80" material="glass"/>
      <geom class="visual" type="box" pos="-0.05 0.575 2.57" size="0.52 0.39 0.03"/>
      <geom class="visual" type="box" pos="0.40 0 1.01" size="0.22 0.19 0.11" material="steel_dark"/>
      <geom class="visual" type="box" pos="0.68 0 0.70" size="0.10 0.10 0.16" material="steel_dark"/>
      <geom class="visual" type="cylinder" pos="0.703 0 0.582" zaxis="0 1 0" size="0.06 0.12" material="pin"/>
      <site name="lift_cyl_barrel" class="pin" pos="0.703 0 0.582"/>

      <!-- lower boom: foot pin to knee, 210 kg of excavator.xml's 400 kg boom (its section volume) -->
      <body name="boom_lower" pos="0.4 0 1.1">
        <inertial pos="0.5938 0 0.4981" euler="0 -0.698 0" mass="210" diaginertia="4.375 44.86 43.63"/>
        <joint name="lift" class="lift_joint"/>
        <site name="lift_pivot" class="pivot" pos="0 0 0"/>
        <geom class="visual" type="box" pos="0.5938 0 0.4981" euler="0 -0.698 0" size="0.7751 0.15 0.2"/>
        <geom class="visual" type="cylinder" pos="1.111 0 0.932" zaxis="0 1 0" size="0.15 0.16"/>
        <geom class="visual" type="cylinder" pos="0 0 0" zaxis="0 1 0" size="0.1 0.2" material="pin"/>
        <!-- lift-cylinder rod bracket under the knee -->
        <geom class="visual" type="box" pos="1.302 0 0.7305" euler="0 0.515 0" size="0.1046 0.07 0.05" material="steel_dark"/>
        <geom class="visual" type="cylinder" pos="1.393 0 0.679" zaxis="0 1 0" size="0.055 0.1" material="pin"/>
        <site name="lift_cyl_rod" class="pin" pos="1.393 0 0.679"/>
        <!-- knuckle-cylinder barrel bracket: a plate on top of the lower boom, 0.21 m high -->
        <geom class="visual" type="box" pos="0.75 0 0.995" size="0.06 0.07 0.11" material="steel_dark"/>
        <geom class="visual" type="cylinder" pos="0.75 0 1.10" zaxis="0 1 0" size="0.05 0.1" material="pin"/>
        <site name="knuckle_cyl_barrel" class="pin" pos="0.75 0 1.10"/>

        <!-- upper boom: knee to stick pivot, the other 190 kg -->
        <body name="boom_upper" pos="1.111 0 0.932">
          <inertial pos="0.8104 0 0.1546" euler="0 -0.1885 0" mass="190" diaginertia="3.072 56.02 55.43"/>
          <joint name="knuckle" class="knuckle_joint"/>
          <site name="knuckle_pivot" class="pivot" pos="0 0 0"/>
          <geom class="visual" type="box" pos="0.8104 0 0.1546" euler="0 -0.1885 0" size="0.925 0.14 0.17"/>
          <geom class="visual" type="cylinder" pos="0 0 0" zaxis="0 1 0" size="0.08 0.19" material="pin"/>
          <geom class="visual" type="cylinder" pos="1.719 0 0.328" zaxis="0 1 0" size="0.09 0.17" material="pin"/>
          <!-- knuckle-cylinder rod bracket and crowd-cylinder barrel bracket on top of the upper boom -->
          <geom class="visual" type="box" pos="0.489 0 0.307" size="0.05 0.07 0.045" material="steel_dark"/>
          <geom class="visual" type="cylinder" pos="0.489 0 0.348" zaxis="0 1 0" size="0.05 0.1" material="pin"/>
          <site name="knuckle_cyl_rod" class="pin" pos="0.489 0 0.348"/>
          <geom class="visual" type="box" pos="0.0105 0 0.1945" euler="0 -1.3391 0" size="0.0457 0.07 0.05" material="steel_dark"/>
          <geom class="visual" type="cylinder" pos="0.021 0 0.239" zaxis="0 1 0" size="0.05 0.1" material="pin"/>
          <site name="crowd_cyl_barrel" class="pin" pos="0.021 0 0.239"/>

          <body name="stick" pos="1.719 0 0.328">
            <inertial pos="0.1421 0 -0.6177" mass="190" fullinertia="72.6292 75.3967 4.3003 0 12.7599 0"/>
            <joint name="crowd" class="crowd_joint"/>
            <site name="crowd_pivot" class="pivot" pos="0 0 0"/>
            <!-- arm (stick) 1.599 m pivot to pivot, tail above the pivot carries the crowd-cylinder rod pin -->
            <geom class="visual" type="box" pos="0.1753 0 -0.8314" euler="0 -1.7786 0" size="0.8497 0.11 0.14" material="steel_dark"/>
            <geom class="visual" type="box" pos="0.0055 0 0.2625" euler="0 -1.5498 0" size="0.2626 0.11 0.11" material="steel_dark"/>
            <geom class="visual" type="cylinder" pos="0 0 0" zaxis="0 1 0" size="0.085 0.13" material="pin"/>
            <geom class="visual" type="cylinder" pos="0.33 0 -1.565" zaxis="0 1 0" size="0.07 0.13" material="pin"/>
            <geom class="visual" type="cylinder" pos="0.011 0 0.525" zaxis="0 1 0" size="0.05 0.13" material="pin"/>
            <!-- curl-cylinder barrel bracket on the front of the arm, beside the pivot boss -->
            <geom class="visual" type="box" pos="0.09 0 0.028" euler="0 -0.3016 0" size="0.07 0.06 0.05" material="steel_dark"/>
            <geom class="visual" type="cylinder" pos="0.135 0 0.042" zaxis="0 1 0" size="0.045 0.09" material="pin"/>
            <!-- side-link pivot boss near the arm tip -->
            <geom class="visual" type="cylinder" pos="0.254 0 -1.348" zaxis="0 1 0" size="0.05 0.13" material="pin"/>
            <site name="crowd_cyl_rod" class="pin" pos="0.011 0 0.525"/>
            <site name="curl_cyl_barrel" class="pin" pos="0.135 0 0.042"/>

            <!-- four-bar bucket linkage, side link: hinged on the arm at K, carries the rod pin P.
                 Two 20 mm plates at y = +-0.10 straddling the rod eye; 0.356 m pin to pin. -->
            <body name="bucket_link" pos="0.254 0 -1.348">
              <inertial pos="0.15273 0 0.09142" mass="18" fullinertia="0.24860 0.19730 0.33119 0 -0.07703 0"/>
              <joint name="curl_link" class="linkage_joint"/>
              <geom class="visual" type="box" pos="0.15273 0.10 0.09142" euler="0 -0.5393 0" size="0.178 0.01 0.045" material="steel_dark"/>
              <geom class="visual" type="box" pos="0.15273 -0.10 0.09142" euler="0 -0.5393 0" size="0.178 0.01 0.045" material="steel_dark"/>
              <geom class="visual" type="cylinder" pos="0.30546 0 0.18283" zaxis="0 1 0" size="0.045 0.15" material="pin"/>
              <site name="curl_cyl_rod" class="pin" pos="0.30546 0 0.18283"/>
            </body>

            <body name="bucket" pos="0.33 0 -1.565">
              <inertial pos="0.3214 0 -0.2202" mass="160" fullinertia="20.4613 17.314 15.8273 0 1.9388 0"/>
              <joint name="curl" class="curl_joint"/>
              <site name="curl_pivot" class="pivot" pos="0 0 0"/>
              <site name="bucket_tip" class="pin" pos="0.34 0 -0.745" rgba="0.1 1 0.1 1"/>
              <!-- 0.70 m wide open shell: top plate, two back plates, bottom plate, side plates, ears, cutting edge -->
              <geom class="visual" type="box" pos="0.1325 0 -0.0495" euler="0 -0.4923 0" size="0.3206 0.35 0.007" material="bucket_steel"/>
              <geom class="visual" type="box" pos="0.5085 0 -0.0425" euler="0 0.9965 0" size="0.1721 0.35 0.007" material="bucket_steel"/>
              <geom class="visual" type="box" pos="0.583 0 -0.3495" euler="0 1.6872 0" size="0.1636 0.35 0.007" material="bucket_steel"/>
              <geom class="visual" type="box" pos="0.452 0 -0.6285" euler="0 2.3365 0" size="0.1616 0.35 0.007" material="bucket_steel"/>
              <geom class="visual" type="mesh" mesh="bucket_side_left" material="bucket_steel"/>
              <geom class="visual" type="mesh" mesh="bucket_side_right" material="bucket_steel"/>
              <!-- ears: carry the bucket pivot and the H-link pin Q (0.240, 0, 0.067) -->
              <geom class="visual" type="box" pos="0.12 0.17 0.0335" euler="0 -0.2725 0" size="0.20 0.01 0.08" material="bucket_steel"/>
              <geom class="visual" type="box" pos="0.12 -0.17 0.0335" euler="0 -0.2725 0" size="0.20 0.01 0.08" material="bucket_steel"/>
              <geom class="visual" type="box" pos="0.34 0 -0.745" euler="0 2.3365 0" size="0.03 0.36 0.015" material="steel_dark"/>
              <geom class="visual" type="cylinder" pos="0 0 0" zaxis="0 1 0" size="0.06 0.17" material="pin"/>
              <geom class="visual" type="cylinder" pos="0.24 0 0.067" zaxis="0 1 0" size="0.045 0.18" material="pin"/>
              <!-- collision: the outer shell and the cutting edge, the only geoms that can touch the floor -->
              <geom name="bucket_back_upper" class="collision" type="box" pos="0.5085 0 -0.0425" euler="0 0.9965 0" size="0.1721 0.35 0.007"/>
              <geom name="bucket_back_lower" class="collision" type="box" pos="0.583 0 -0.3495" euler="0 1.6872 0" size="0.1636 0.35 0.007"/>
              <geom name="bucket_bottom" class="collision" type="box" pos="0.452 0 -0.6285" euler="0 2.3365 0" size="0.1616 0.35 0.007"/>
              <geom name="bucket_edge" class="collision" type="capsule" pos="0.34 0 -0.745" zaxis="0 1 0" size="0.02 0.35"/>
              <!-- payload: a welded child with no mass of its own; the twin sets its mass and inertia at
                   run time (soil in the bucket, scenario [payload]). Centre of the heaped load. -->
              <!-- four-bar bucket linkage, H-link (dog bone): hinged on the bucket at Q, its top end
                   meets the side link at the rod pin P (equality `bucket_loop`). Two 20 mm plates at
                   y = +-0.14 outside the side link; 0.333 m pin to pin. -->
              <body name="bucket_hlink" pos="0.24 0 0.067">
                <inertial pos="-0.00527 0 0.16641" mass="22" fullinertia="0.43191 0.21209 0.24768 0 0.00584 0"/>
                <joint name="curl_hlink" class="linkage_joint"/>
                <geom class="visual" type="box" pos="-0.00527 0.14 0.16641" euler="0 -1.6024 0" size="0.166 0.01 0.05" material="yellow"/>
                <geom class="visual" type="box" pos="-0.00527 -0.14 0.16641" euler="0 -1.6024 0" size="0.166 0.01 0.05" material="yellow"/>
                <site name="curl_hlink_rod" class="pin" pos="-0.01054 0 0.33283"/>
              </body>
              <body name="payload" pos="0.36 0 -0.36">
                <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
                <site name="payload" class="pin" pos="0 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- lift cylinder: excavator.xml's boom cylinder, 110/60 mm, stroke 800 mm -->
    <spatial name="lift_cyl" class="cylinder" range="1.21 2.01" width="0.030">
      <site site="lift_cyl_barrel"/>
      <site site="lift_cyl_rod"/>
    </spatial>
    <!-- knuckle cylinder 100/60 mm bore/rod on top of the knee: barrel pin on the lower boom
         (0.75, 0, 1.10), rod pin on the upper boom (0.489, 0, 0.348) from the knee; pivot-pin sides
         0.398 / 0.600 m, pin-triangle angle 119.6 deg at home (0.869 m): the stroke spans the
         knuckle over about -27 .. +27 deg -->
    <spatial name="knuckle_cyl" class="cylinder" range="0.745 0.955" width="0.030">
      <site site="knuckle_cyl_barrel"/>
      <site site="knuckle_cyl_rod"/>
    </spatial>
    <!-- crowd cylinder: excavator.xml's arm cylinder, 95/55 mm, stroke 850 mm -->
    <spatial name="crowd_cyl" class="cylinder" range="1.3 2.15" width="0.0275">
      <site site="crowd_cyl_barrel"/>
      <site site="crowd_cyl_rod"/>
    </spatial>
    <!-- curl cylinder: excavator.xml's bucket cylinder on the same four-bar, 85/50 mm, 600 mm -->
    <spatial name="curl_cyl" class="cylinder" range="1.055 1.655" width="0.025">
      <site site="curl_cyl_barrel"/>
      <site site="curl_cyl_rod"/>
    </spatial>
  </tendon>

  <equality>
    <connect name="bucket_loop" body1="bucket_hlink" body2="bucket_link" anchor="-0.01054 0 0.33283"
             solref="0.002 1" solimp="0.99 0.999 0.001 0.5 2"/>
  </equality>

  <actuator>
    <general name="lift_cyl" tendon="lift_cyl" gainprm="1" biasprm="0 0 0" ctrllimited="false"/>
    <general name="knuckle_cyl" tendon="knuckle_cyl" gainprm="1" biasprm="0 0 0" ctrllimited="false"/>
    <general name="crowd_cyl" tendon="crowd_cyl" gainprm="1" biasprm="0 0 0" ctrllimited="false"/>
    <general name="curl_cyl" tendon="curl_cyl" gainprm="1" biasprm="0 0 0" ctrllimited="false"/>
  </actuator>
</mujoco>
