<!--
  Scene: the wrist rig held by a seated subject whose forearm rests on the rig's support.

  Adds to wrist_rig.xml the subject's hand and forearm, the two wrist muscle actuators (the
  active torque and the co-contraction impedance), the weld that fixes the forearm, and world
  dressing (light, camera, floor-free: nothing collides).

  Tree after build_model(cfg, "scene"):
    world -> shaft (motor) -> handler -> hand (hinge "grip") -> forearm (hinge "wrist")
    forearm == world through the weld "forearm_fixed"
  The grip and wrist springs and the muscles act between bodies of the handler's subtree, so the
  flange sensor reads the grip coupling and the handler's inertial torque only (README.md).

  All of the hand's impedance is here, integrated by MuJoCo every physics step: the grip
  coupling and the passive wrist as joint springs and dampers, the co-contraction stiffness and
  damping as the "cocontraction" actuator. The human model (wristsim.sim.human) sets only the
  controls at the controller tick: the active torque, the planned equilibrium's share of the
  impedance and the co-contraction level (wristsim.sim.model.WristModel.set_muscle_command).

  MJCF cannot nest an element into a body defined in an included file, so the subject's subtree
  is written here under the world and build_model() mounts it on the handler's "grip_mount" site
  (mujoco.MjSpec attach). Loaded directly, this file still compiles, but the hand then hangs on
  the world instead of the handler: always build it through wristsim.model.build_model.

  Per-subject values (hand inertia, grip and wrist stiffness and damping, co-contraction
  stiffness and damping, the muscles' torque limit) are placeholders here (1 for inertias and
  limits, 0 for springs and dampers): build_model() sets them to the representative
  subject of the healthy population (models/populations/healthy.toml), and
  wristsim.model.set_subject_parameters() writes them per world without recompiling.
-->
<mujoco model="wrist_rig scene">
  <include file="wrist_rig.xml"/>

  <default>
    <default class="subject">
      <joint type="hinge" axis="0 0 1" pos="0 0 0" limited="false"/>
      <geom contype="0" conaffinity="0" group="1" material="skin"/>
      <!-- placeholder: solref time constant = 2 * sim.timestep (builder) -->
      <equality solref="0.004 1"/>
      <default class="muscle">
        <!-- gear -1: the wrist joint measures the forearm relative to the hand, so a positive
             muscle ctrl turns the hand in +q (flexion) against the fixed forearm; the actuator
             length is then the wrist angle q (hand relative to forearm, + = flexion) -->
        <motor gear="-1" ctrllimited="false"/>
      </default>
      <default class="cocontraction">
        <!-- force = ctrl (gainprm[0] + gainprm[1] q + gainprm[2] qdot): ctrl is the
             co-contraction level a [-], gainprm = (0, -K_c, -B_c) per subject (placeholders 0),
             so the force on the hand is -a (K_c q + B_c qdot), evaluated every physics step -->
        <general gear="-1" ctrllimited="false" gaintype="affine" gainprm="0 0 0"
                 biastype="none"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="skin" rgba="0.87 0.72 0.62 1"/>
    <material name="sleeve" rgba="0.30 0.45 0.60 1"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.3 -0.4 0.8" dir="-0.3 0.4 -0.8" directional="true"/>
    <camera name="overview" pos="0.05 -0.55 0.45" xyaxes="1 0 0 0 0.63 0.77"/>

    <!-- the subject; build_model mounts "hand" on the handler's grip_mount site -->
    <body name="hand" childclass="subject">
      <!-- hand with fingers flexed around the handle, about the wrist axis: placeholder,
           izz = hand inertia (per subject); mass at the axis adds nothing about z -->
      <inertial pos="0 0 0" mass="0.45" diaginertia="1 1 1"/>
      <!-- grip and palm soft tissue between handle and hand: placeholders (per subject) -->
      <joint name="grip" stiffness="0" damping="0"/>
      <geom name="palm" type="box" size="0.05 0.012 0.04" pos="0.05 0 0.05"/>
      <geom name="fingers" type="capsule" size="0.012 0.03" pos="0.095 0 0.05"/>

      <body name="forearm">
        <!-- forearm about the wrist axis (mass at the axis; it is held still by the weld) -->
        <inertial pos="0 0 0" mass="1.2" diaginertia="3.7e-2 3.7e-2 3.7e-2"/>
        <!-- passive wrist: forearm relative to hand; placeholders (per subject, relaxed). The
             muscles' total torque on it is clamped to +-max_torque (placeholder 1, per
             subject): the saturation of the human model's eq. (H3), applied every step -->
        <joint name="wrist" stiffness="0" damping="0" actuatorfrclimited="true"
               actuatorfrcrange="-1 1"/>
        <geom name="forearm" type="capsule" size="0.03" fromto="-0.02 0 0.05 -0.26 0 0.05"
              material="sleeve"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- the forearm is strapped to the rig's support; soft weld, solref placeholder -->
    <weld name="forearm_fixed" class="subject" body1="forearm"/>
  </equality>

  <actuator>
    <!-- wrist muscle torque on the hand [Nm] at q = qdot = 0, positive = flexion (+q): the
         active torque plus the co-contraction's pull towards the planned equilibrium -->
    <motor name="muscle" class="muscle" joint="wrist"/>
    <!-- the co-contraction impedance about q = 0; ctrl = co-contraction level [-] -->
    <general name="cocontraction" class="cocontraction" joint="wrist"/>
  </actuator>
</mujoco>
