<mujoco model="excavator">
  <!--
    imstwin excavator front: 5-8 t class hydraulic excavator, boom / arm (stick) / bucket.
    Written for MuJoCo 2.2.2 (Debian libmujoco 2.2.2) and loads in current MuJoCo too.
    Include it from a scene (see scene.xml). Units SI, angles in radians.

    World frame: x forward, y to the machine's left, z up; the front moves in the x-z plane (y = 0).
    Swing is LOCKED: the upper structure is welded to the world (no swing DOF), so `base` is fixed.

    Joint signs (chosen so that every joint angle grows when its cylinder extends):
      boom   axis -y : q > 0 raises the boom            (boom cylinder extends)
      arm    axis +y : q > 0 crowds the arm in           (arm cylinder extends)
      bucket axis +y : q > 0 curls the bucket            (bucket cylinder extends)
    Pitch of each link in the side view (counterclockwise from +x seen from -y):
      boom chord = 24.00 deg + q_boom, arm chord = -78.09 deg + q_boom - q_arm,
      bucket tip ray = -65.47 deg + q_boom - q_arm - q_bucket.
    qpos = 0 is the ready pose: boom chord 24 deg up, arm 12 deg off vertical, bucket tip 5 cm above ground.

    Cylinders are spatial tendons between their two pins; the tendon range is the stroke, so the
    tendon limit is the cylinder end stop. Cylinder length L = ten_length, piston x_p = L - L_retracted.
    A general actuator on each tendon takes ctrl = force along the pins in N (> 0 pushes them apart).
    All pins lie in the plane y = 0. Boom and arm: L follows the law of cosines on the
    (pivot, barrel pin, rod pin) triangle. Bucket: a four-bar linkage (side link `bucket_link`
    hinged on the arm, H-link `bucket_hlink` hinged on the bucket, closed at the rod pin by the
    connect equality `bucket_loop`); the cylinder drives the side link and the bucket follows
    through the closed chain (passive hinges: no `_cyl` tendon).
    Dimensions, masses and their basis: README.md in this folder.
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
      <default class="boom_joint">
        <joint axis="0 -1 0" range="-0.7854 0.925" damping="150"/>
      </default>
      <default class="arm_joint">
        <joint axis="0 1 0" range="-1.1345 0.9599" damping="100"/>
      </default>
      <default class="bucket_joint">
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
        <!-- end stop: time constant 2 ms (refsafe's floor at the 1 ms step), critically damped,
             constant impedance 0.999. Held statically by a force F it yields
             F invweight0 (1-d)/d^2 dmax^2 timeconst^2: at the port reliefs' 34 MPa 0.13 mm on the
             bucket cylinder, under 2 um on boom and arm (README.md, "End stops") -->
        <tendon limited="true" solreflimit="0.002 1" solimplimit="0.999 0.999 0.001 0.5 2"
                rgba="0.82 0.84 0.88 1"/>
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
      <!-- fixed body: its mass never enters the dynamics (5 t box, for completeness). mj_energyPos
           still counts it, so energy[0] carries a constant 5000*9.81*0.8 = 39240 J: use differences -->
      <inertial pos="-0.3 0 0.8" mass="5000" diaginertia="1700 2900 3300"/>
      <!-- undercarriage: two tracks and the centre frame -->
      <geom class="visual" type="box" pos="0 0.75 0.28" size="1.30 0.20 0.28" material="track"/>
      <geom class="visual" type="box" pos="0 -0.75 0.28" size="1.30 0.20 0.28" material="track"/>
      <geom class="visual" type="box" pos="0 0 0.36" size="0.70 0.55 0.14" material="steel_dark"/>
      <geom class="visual" type="cylinder" pos="0 0 0.56" size="0.55 0.06" material="steel_dark"/>
      <!-- upper frame, counterweight, engine hood, cab -->
      <geom class="visual" type="box" pos="-0.25 0 0.785" size="1.00 0.95 0.165"/>
      <geom class="visual" type="box" pos="-1.10 0 1.175" size="0.25 0.95 0.225"/>
      <geom class="visual" type="box" pos="-0.60 -0.40 1.15" size="0.25 0.55 0.20"/>
      <geom class="visual" type="box" pos="-0.05 0.575 1.75" size="0.50 0.375 0.80" material="glass"/>
      <geom class="visual" type="box" pos="-0.05 0.575 2.57" size="0.52 0.39 0.03"/>
      <!-- boom foot bracket and boom-cylinder foot bracket -->
      <geom class="visual" type="box" pos="0.40 0 1.01" size="0.22 0.19 0.11" material="steel_dark"/>
      <geom class="visual" type="box" pos="0.68 0 0.70" size="0.10 0.10 0.16" material="steel_dark"/>
      <geom class="visual" type="cylinder" pos="0.703 0 0.582" zaxis="0 1 0" size="0.06 0.12" material="pin"/>
      <site name="boom_cyl_barrel" class="pin" pos="0.703 0 0.582"/>

      <body name="boom" pos="0.4 0 1.1">
        <inertial pos="1.2395 0 0.7843" mass="400" fullinertia="59.7785 311.963 257.8085 0 -106.8485 0"/>
        <joint name="boom" class="boom_joint"/>
        <site name="boom_pivot" class="pivot" pos="0 0 0"/>
        <!-- bent boom: lower segment foot -> knee, upper segment knee -> arm pivot; chord 3.098 m -->
        <geom class="visual" type="box" pos="0.5938 0 0.4981" euler="0 -0.698 0" size="0.7751 0.15 0.2"/>
        <geom class="visual" type="box" pos="1.9214 0 1.0866" euler="0 -0.1885 0" size="0.925 0.14 0.17"/>
        <geom class="visual" type="cylinder" pos="1.111 0 0.932" zaxis="0 1 0" size="0.19 0.145"/>
        <geom class="visual" type="cylinder" pos="0 0 0" zaxis="0 1 0" size="0.1 0.2" material="pin"/>
        <geom class="visual" type="cylinder" pos="2.83 0 1.26" zaxis="0 1 0" size="0.09 0.17" material="pin"/>
        <!-- boom-cylinder rod bracket under the knee, arm-cylinder barrel bracket on top of it -->
        <geom class="visual" type="box" pos="1.302 0 0.7305" euler="0 0.515 0" size="0.1046 0.07 0.05" material="steel_dark"/>
        <geom class="visual" type="cylinder" pos="1.393 0 0.679" zaxis="0 1 0" size="0.055 0.1" material="pin"/>
        <geom class="visual" type="box" pos="1.1215 0 1.1265" euler="0 -1.3391 0" size="0.0457 0.07 0.05" material="steel_dark"/>
        <geom class="visual" type="cylinder" pos="1.132 0 1.171" zaxis="0 1 0" size="0.05 0.1" material="pin"/>
        <site name="boom_cyl_rod" class="pin" pos="1.393 0 0.679"/>
        <site name="arm_cyl_barrel" class="pin" pos="1.132 0 1.171"/>

        <body name="arm" pos="2.83 0 1.26">
          <inertial pos="0.1421 0 -0.6177" mass="190" fullinertia="72.6292 75.3967 4.3003 0 12.7599 0"/>
          <joint name="arm" class="arm_joint"/>
          <site name="arm_pivot" class="pivot" pos="0 0 0"/>
          <!-- arm (stick) 1.599 m pivot to pivot, tail above the pivot carries the arm-cylinder rod pin -->
          <geom class="visual" type="box" pos="0.1753 0 -0.8314" euler="0 -1.7786 0" size="0.8497 0.11 0.14" material="steel_dark"/>
          <geom class="visual" type="box" pos="0.0055 0 0.2625" euler="0 -1.5498 0" size="0.2626 0.11 0.11" material="steel_dark"/>
          <geom class="visual" type="cylinder" pos="0 0 0" zaxis="0 1 0" size="0.085 0.13" material="pin"/>
          <geom class="visual" type="cylinder" pos="0.33 0 -1.565" zaxis="0 1 0" size="0.07 0.13" material="pin"/>
          <geom class="visual" type="cylinder" pos="0.011 0 0.525" zaxis="0 1 0" size="0.05 0.13" material="pin"/>
          <!-- bucket-cylinder barrel bracket on the front of the arm, beside the pivot boss -->
          <geom class="visual" type="box" pos="0.09 0 0.028" euler="0 -0.3016 0" size="0.07 0.06 0.05" material="steel_dark"/>
          <geom class="visual" type="cylinder" pos="0.135 0 0.042" zaxis="0 1 0" size="0.045 0.09" material="pin"/>
          <!-- side-link pivot boss near the arm tip -->
          <geom class="visual" type="cylinder" pos="0.254 0 -1.348" zaxis="0 1 0" size="0.05 0.13" material="pin"/>
          <site name="arm_cyl_rod" class="pin" pos="0.011 0 0.525"/>
          <site name="bucket_cyl_barrel" class="pin" pos="0.135 0 0.042"/>

          <!-- four-bar bucket linkage, side link: hinged on the arm at K, carries the rod pin P.
               Two 20 mm plates at y = +-0.10 straddling the rod eye; 0.356 m pin to pin. -->
          <body name="bucket_link" pos="0.254 0 -1.348">
            <inertial pos="0.15273 0 0.09142" mass="18" fullinertia="0.24860 0.19730 0.33119 0 -0.07703 0"/>
            <joint name="bucket_link" class="linkage_joint"/>
            <geom class="visual" type="box" pos="0.15273 0.10 0.09142" euler="0 -0.5393 0" size="0.178 0.01 0.045" material="steel_dark"/>
            <geom class="visual" type="box" pos="0.15273 -0.10 0.09142" euler="0 -0.5393 0" size="0.178 0.01 0.045" material="steel_dark"/>
            <geom class="visual" type="cylinder" pos="0.30546 0 0.18283" zaxis="0 1 0" size="0.045 0.15" material="pin"/>
            <site name="bucket_cyl_rod" class="pin" pos="0.30546 0 0.18283"/>
          </body>

          <body name="bucket" pos="0.33 0 -1.565">
            <inertial pos="0.3214 0 -0.2202" mass="160" fullinertia="20.4613 17.314 15.8273 0 1.9388 0"/>
            <joint name="bucket" class="bucket_joint"/>
            <site name="bucket_pivot" class="pivot" pos="0 0 0"/>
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
              <joint name="bucket_hlink" class="linkage_joint"/>
              <geom class="visual" type="box" pos="-0.00527 0.14 0.16641" euler="0 -1.6024 0" size="0.166 0.01 0.05" material="yellow"/>
              <geom class="visual" type="box" pos="-0.00527 -0.14 0.16641" euler="0 -1.6024 0" size="0.166 0.01 0.05" material="yellow"/>
              <site name="bucket_hlink_rod" class="pin" pos="-0.01054 0 0.33283"/>
            </body>
            <body name="payload" pos="0.36 0 -0.36">
              <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
              <site name="payload" class="pin" pos="0 0 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- boom cylinder 110/60 mm bore/rod, stroke 800 mm, pin-to-pin 1210 mm retracted, 2010 mm extended.
         Barrel pin on base (0.703, 0, 0.582), rod pin on boom (1.393, 0, 0.679); pivot-pin sides
         0.600 / 1.550 m; the stroke spans q_boom = -39.9 .. +47.8 deg (length 1.619 m at qpos 0). -->
    <spatial name="boom_cyl" class="cylinder" range="1.21 2.01" width="0.030">
      <site site="boom_cyl_barrel"/>
      <site site="boom_cyl_rod"/>
    </spatial>
    <!-- arm cylinder 95/55 mm bore/rod, stroke 850 mm, pin-to-pin 1300 mm retracted, 2150 mm extended.
         On top of the boom: barrel pin on boom (1.132, 0, 1.171), rod pin on the arm tail above the
         arm pivot (0.011, 0, 0.525); sides 1.700 / 0.525 m; q_arm = -60.0 .. +50.4 deg (1.816 m at qpos 0). -->
    <spatial name="arm_cyl" class="cylinder" range="1.3 2.15" width="0.0275">
      <site site="arm_cyl_barrel"/>
      <site site="arm_cyl_rod"/>
    </spatial>
    <!-- bucket cylinder 85/50 mm bore/rod, stroke 600 mm, pin-to-pin 1055 mm retracted, 1655 mm extended.
         Four-bar linkage: barrel pin on the arm (0.135, 0, 0.042), rod pin P on the side link
         `bucket_link` (hinged on the arm at K), which the H-link `bucket_hlink` (hinged on the bucket
         at Q) joins at P (equality `bucket_loop`). The tendon spans only the side-link hinge; the
         bucket follows through the closed chain: q_bucket about -61.8 .. +107.7 deg over the stroke
         (1.2796 m at qpos 0). Geometry and its basis: README.md. -->
    <spatial name="bucket_cyl" class="cylinder" range="1.055 1.655" width="0.025">
      <site site="bucket_cyl_barrel"/>
      <site site="bucket_cyl_rod"/>
    </spatial>
  </tendon>

  <equality>
    <!-- closes the bucket four-bar at the rod pin P: the H-link's top end (anchor, in `bucket_hlink`)
         stays on the side link's rod pin (its position in `bucket_link` at qpos 0 = site
         bucket_cyl_rod). Stiff: refsafe clamps the time constant to 2 timesteps (0.002 s at 1 ms),
         flat impedance 0.999 (a softer pin damps the bucket's oil-column mode, README.md). -->
    <connect name="bucket_loop" body1="bucket_hlink" body2="bucket_link" anchor="-0.01054 0 0.33283"
             solref="0.002 1" solimp="0.999 0.999 0.001 0.5 2"/>
  </equality>

  <actuator>
    <!-- ctrl = cylinder force along the pin line in N, > 0 pushes the pins apart; the Rust hydraulics set it -->
    <general name="boom_cyl" tendon="boom_cyl" gainprm="1" biasprm="0 0 0" ctrllimited="false"/>
    <general name="arm_cyl" tendon="arm_cyl" gainprm="1" biasprm="0 0 0" ctrllimited="false"/>
    <general name="bucket_cyl" tendon="bucket_cyl" gainprm="1" biasprm="0 0 0" ctrllimited="false"/>
  </actuator>
</mujoco>
