<!--
  quad_mj quadcopter: the paper's Table I airframe (Shen & Chan, "Physics-Aware End-to-End Deep
  Reinforcement Learning for Quadcopter Control with Actuator Dynamics").

  This file is the readable template. quad_mj.model.build_spec(airframe) loads it and rewrites
  every number that an Airframe determines (mass, inertia, rotor sites, gears, motor time
  constant, control ranges, hover keyframe, gravity, timestep), so that the model and the
  Airframe can never disagree; a test checks that this file, compiled as it is, equals the
  model built for the default Airframe().

  Frames: body x forward, y left, z up; the free joint's qvel[3:6] is the body rate (P, Q, R).
  Rotors ('x' layout) 1 front-left, 2 rear-left, 3 rear-right, 4 front-right; rotors 1 and 3
  spin counter-clockwise seen from above, 2 and 4 clockwise (the convention of eq. (18)).

  Actuators: one per rotor, driven by the quad_mj.rotor engine plugin (quad_mj/sim/rotor/rotor.c,
  loaded by quad_mj before it compiles this file) along a site transmission on the rotor axis.
  The activation (act) is the rotor speed in RPM and follows the commanded speed (ctrl, clamped
  to [rpm_min, rpm_max] by ctrlrange) with the motor time constant Tm: dyntype filterexact,
  dynprm = Tm, the exact solution of the lag (30). The plugin turns it into the thrust ct w^2
  (16), gainprm = (ct, Jm, spin); gear = (0 0 1 0 0 -s_i cq/ct) carries the thrust along +z
  and the rotor's drag reaction about z; and it adds the rotor gyroscopic torque (18) to the
  free joint as a passive force. Spin s_i is +1 (counter-clockwise, class rotor_ccw) for
  rotors 1 and 3, -1 (class rotor_cw) for rotors 2 and 4.

  No collisions: the paper's plant has no ground, and the geoms are visual only (group 2).
-->
<mujoco model="quad_mj_quadcopter">
  <compiler autolimits="true" angle="radian" inertiafromgeom="false"/>

  <option timestep="0.005" integrator="Euler" gravity="0 0 -9.81" density="0" viscosity="0">
    <flag contact="disable"/>
  </option>

  <extension>
    <plugin plugin="quad_mj.rotor">
      <instance name="rotors"/>
    </plugin>
  </extension>

  <default>
    <default class="quad">
      <geom contype="0" conaffinity="0" group="2" mass="0"/>
      <site group="3" size="0.01"/>
      <default class="rotor">
        <general dyntype="filterexact" dynprm="0.076" ctrlrange="1500 9000" actearly="true"/>
        <default class="rotor_ccw">
          <general gainprm="1.4865e-07 3.7882e-06 1"/>
        </default>
        <default class="rotor_cw">
          <general gainprm="1.4865e-07 3.7882e-06 -1"/>
        </default>
      </default>
      <default class="arm">
        <geom type="capsule" size="0.012" rgba="0.25 0.25 0.28 1"/>
      </default>
      <default class="prop_ccw">
        <geom type="cylinder" size="0.12 0.004" rgba="0.20 0.55 0.90 0.6"/>
      </default>
      <default class="prop_cw">
        <geom type="cylinder" size="0.12 0.004" rgba="0.95 0.55 0.15 0.6"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <body name="quad" pos="0 0 1" childclass="quad">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1.023" diaginertia="0.0095 0.0095 0.0186"/>
      <camera name="chase" pos="-1.5 0 0.6" xyaxes="0 -1 0 0.35 0 1" mode="trackcom"/>
      <geom name="hub" type="box" size="0.05 0.05 0.02" rgba="0.15 0.15 0.18 1"/>
      <geom name="nose" type="sphere" size="0.02" pos="0.06 0 0" rgba="0.9 0.1 0.1 1"/>
      <site name="imu" pos="0 0 0"/>
      <geom name="arm1" class="arm" fromto="0 0 0  0.15718983745776952 0.15718983745776952 0"/>
      <geom name="arm2" class="arm" fromto="0 0 0 -0.15718983745776952 0.15718983745776952 0"/>
      <geom name="arm3" class="arm" fromto="0 0 0 -0.15718983745776952 -0.15718983745776952 0"/>
      <geom name="arm4" class="arm" fromto="0 0 0  0.15718983745776952 -0.15718983745776952 0"/>
      <geom name="prop1" class="prop_ccw" pos=" 0.15718983745776952 0.15718983745776952 0.01"/>
      <geom name="prop2" class="prop_cw" pos="-0.15718983745776952 0.15718983745776952 0.01"/>
      <geom name="prop3" class="prop_ccw" pos="-0.15718983745776952 -0.15718983745776952 0.01"/>
      <geom name="prop4" class="prop_cw" pos=" 0.15718983745776952 -0.15718983745776952 0.01"/>
      <site name="rotor1" pos=" 0.15718983745776952 0.15718983745776952 0"/>
      <site name="rotor2" pos="-0.15718983745776952 0.15718983745776952 0"/>
      <site name="rotor3" pos="-0.15718983745776952 -0.15718983745776952 0"/>
      <site name="rotor4" pos=" 0.15718983745776952 -0.15718983745776952 0"/>
    </body>
  </worldbody>

  <actuator>
    <plugin name="rotor1" class="rotor_ccw" instance="rotors" site="rotor1" gear="0 0 1 0 0 -0.019677093844601413"/>
    <plugin name="rotor2" class="rotor_cw" instance="rotors" site="rotor2" gear="0 0 1 0 0 0.019677093844601413"/>
    <plugin name="rotor3" class="rotor_ccw" instance="rotors" site="rotor3" gear="0 0 1 0 0 -0.019677093844601413"/>
    <plugin name="rotor4" class="rotor_cw" instance="rotors" site="rotor4" gear="0 0 1 0 0 0.019677093844601413"/>
  </actuator>

  <keyframe>
    <!-- Level at 1 m, at rest, every rotor at the hover speed sqrt(m g / (4 ct)) = 4108.279 RPM. -->
    <key name="hover" qpos="0 0 1 1 0 0 0" act="4108.27841852 4108.27841852 4108.27841852 4108.27841852"
         ctrl="4108.27841852 4108.27841852 4108.27841852 4108.27841852"/>
  </keyframe>
</mujoco>
