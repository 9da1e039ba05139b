<!--
  DH-GT: a 3-DOF desktop haptic device of the Phantom Omni / Geomagic Touch class.

  Frame: the world frame IS the device frame of the paper and the device SDK:
  x right, y up (vertical), z toward the patient, origin at the tip's home position.
  Gravity therefore points along -y.

  Kinematics (rehab_gym/device/kinematics.py is the analytic twin of this model):
    * q1 (turret): rotation about +y through the shoulder pivot, which sits
      0.065 m above and 0.14 m behind the home tip position. Public specifications
      do not give this placement; it is chosen so that the whole admissible box of
      the paper's Table 4 is within the arm's reach, as it is for the real device.
    * q2 (shoulder): upper-arm elevation above the horizontal, rotation about -x.
    * elbow_rel: the forearm's angle relative to the upper arm, rotation about -x.
      The device's third coordinate q3 is the forearm's ABSOLUTE angle from the
      downward vertical, q3 = q2 + elbow_rel, because the real device drives the
      forearm through a parallelogram/capstan from the base. Motor 3 therefore
      acts on the fixed tendon "q3" = q2 + elbow_rel, which maps its torque to
      generalised forces on both joints exactly as the mechanism does.
    * Two links of 0.135 m (paper, device_facts_public.link_lengths_m).

  Masses and inertias are plausible estimates for this class of device (public
  specifications give no per-link values): aluminium tubes of ~0.03 kg and
  ~0.015 kg, a gimbal plus stylus of ~0.025 kg at the tip (moving mass ~0.07 kg,
  plus the 0.15 kg turret which only rotates about the vertical). Reflected rotor
  inertia of a small DC motor through a ~12:1 capstan is ~1e-4 kg m^2 (armature).
  Joint friction (1 mN m) and damping (0.2 mN m s/rad) are those of a
  low-friction capstan drive.

  Actuator limits: peak torque 3.3 N x 0.135 m = 0.4455 N m per motor (ctrlrange of
  the torque motors; in the simulation scene, where rehab_gym/scene.py makes them PD+G
  servos, the same limit bounds the servo torque plus gravity compensation); the
  continuous rating 0.88 N x 0.135 m =
  0.1188 N m is read by rehab_gym/device/physics.py and reported, not enforced.
  Joint ranges are chosen so the elbow-up branch covers the paper's Table 4 box
  and the vertical-spiral levels; `rehab-gym workspace` shows the result.
-->
<mujoco model="dhgt">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 -9.81 0" integrator="implicitfast"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>

  <default>
    <joint type="hinge" damping="0.0002" frictionloss="0.001" armature="0.0001"/>
    <geom contype="0" conaffinity="0" rgba="0.75 0.75 0.78 1"/>
    <motor ctrlrange="-0.4455 0.4455"/>
  </default>

  <worldbody>
    <light name="key" pos="0.3 0.6 0.5" dir="-0.4 -0.7 -0.6" directional="true"/>
    <camera name="side" pos="1.0 0.08 0.1" xyaxes="0 0 -1 0 1 0" fovy="40"/>
    <camera name="oblique" pos="0.95 0.65 0.9" xyaxes="0.707 0 -0.707 -0.32 0.89 -0.32" fovy="40"/>
    <geom name="table" type="box" pos="0 -0.16 -0.12" size="0.25 0.005 0.25" rgba="0.35 0.33 0.3 1"/>
    <geom name="pedestal" type="cylinder" fromto="0 -0.155 -0.14 0 0.035 -0.14" size="0.02" rgba="0.2 0.2 0.22 1"/>

    <body name="turret" pos="0 0.065 -0.14">
      <joint name="q1" axis="0 1 0" range="-1.05 1.05"/>
      <inertial pos="0 0 0" mass="0.15" diaginertia="6.8e-5 6.8e-5 6.8e-5"/>
      <geom name="turret" type="cylinder" fromto="0 -0.03 0 0 0.01 0" size="0.03" rgba="0.2 0.2 0.22 1"/>

      <body name="upper_arm">
        <joint name="q2" axis="-1 0 0" range="-0.6 1.75"/>
        <inertial pos="0 0 0.0675" mass="0.03" diaginertia="4.6e-5 4.6e-5 1e-6"/>
        <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0 0.135" size="0.006"/>

        <body name="forearm" pos="0 0 0.135">
          <joint name="elbow_rel" axis="-1 0 0" range="-1.45 1.45"/>
          <inertial pos="0 -0.0675 0" mass="0.015" diaginertia="2.3e-5 1e-6 2.3e-5"/>
          <geom name="forearm" type="capsule" fromto="0 0 0 0 -0.135 0" size="0.005"/>

          <body name="stylus" pos="0 -0.135 0">
            <inertial pos="0 0 0" mass="0.025" diaginertia="5e-6 5e-6 5e-6"/>
            <geom name="gimbal" type="sphere" size="0.008" rgba="0.9 0.55 0.1 1"/>
            <geom name="stylus" type="capsule" fromto="0 0 0 0 0.02 0.06" size="0.005" rgba="0.9 0.9 0.9 1"/>
            <site name="tip" pos="0 0 0" size="0.004" rgba="1 0 0 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="q3">
      <joint joint="q2" coef="1"/>
      <joint joint="elbow_rel" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="m1" joint="q1"/>
    <motor name="m2" joint="q2"/>
    <motor name="m3" tendon="q3"/>
  </actuator>

  <sensor>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
  </sensor>
</mujoco>
