<!--
  Probe scene: the rig with its handler driven along an imposed trajectory, for impedance and
  passivity experiments (energy into the robot under imposed motion of the port).

  A mocap body "probe" turns about the axis; the weld "probe_drive" ties the handler to it with
  a time constant of 2 * sim.timestep (set by build_model(cfg, "probe")), so the handler follows
  the probe's orientation whatever the motor does: a very stiff, passive environment. Set the
  probe angle with wristsim.model.WristModel.set_probe_angle(mocap_quat, angle).

  The weld is a body-level force on the handler's subtree, so the flange sensor reads it
  (README.md): sensor = J_h * qacc - (weld torque on the handler).
-->
<mujoco model="wrist_rig probe">
  <include file="wrist_rig.xml"/>

  <default>
    <default class="probe">
      <geom contype="0" conaffinity="0" group="1" material="probe"/>
      <!-- placeholder: solref time constant = 2 * sim.timestep (builder) -->
      <equality solref="0.004 1"/>
    </default>
  </default>

  <asset>
    <material name="probe" rgba="0.2 0.7 0.3 0.5"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.3 -0.4 0.8" dir="-0.3 0.4 -0.8" directional="true"/>
    <body name="probe" childclass="probe" mocap="true" pos="0 0 0.01">
      <geom name="probe_marker" type="box" size="0.05 0.003 0.003" pos="0.05 0 0.02"/>
    </body>
  </worldbody>

  <equality>
    <weld name="probe_drive" class="probe" body1="handler" body2="probe"/>
  </equality>
</mujoco>
