<!--
  Open-chain scene: the wrist rig held by a seated subject whose forearm rests, fixed, on the
  rig's support. The same physics as scene.xml without its loop-closing weld: two open chains,
  joined by the grip.

  Tree after build_model(cfg, "scene") with sim.scene = "open":
    world -> shaft (hinge "motor") -> handler                 (wrist_rig.xml)
    world -> forearm (no joint: fixed) -> hand (hinge "wrist")
    grip: fixed tendon "grip" = hand angle - handler angle, driven by the actuator "grip"
  The forearm is a child of the world, so nothing holds it but the tree; the hand turns on the
  wrist hinge; the grip's spring-damper acts on the tendon of the two hinge angles, between the
  two chains. No equality constraint, no mounting (the subject is not inside the handler).

  Sign conventions as in scene.xml (wristsim.sim.model): the "wrist" hinge turns about -z, so
  qpos[wrist] = -(wrist angle) as in scene.xml, where it measures the forearm relative to the
  hand, and the wrist angle q_w = -qpos[wrist] is the hand's angle about +z.
    tendon "grip"  = -qpos[wrist] - qpos[motor] = hand angle - handler angle = q_g  (scene.xml's
                     "grip" joint angle)
    tendon "wrist" = -qpos[wrist] = q_w
  The grip is an actuator, not a passive tendon spring, so that the torque sensor's companion
  "grip_force" reads its force: the flange sensor of this scene is
    flange_z = sensordata[flange_torque z] + sensordata[grip_force] = J_h qacc + f_g     (M1)
  f_g = -k_g q_g - b_g qdot_g, the force of the grip on the hand (scene.xml: qfrc_passive[grip]);
  the handler carries -f_g. The torque sensor alone reads J_h qacc here: the grip's force
  reaches the handler in joint space, which a body-level sensor does not see
  (models/wrist_rig/README.md, "Where the torque sensor sits").

  The muscles act on the tendon "wrist" and are clamped to +-max_torque there
  (tendon actuatorfrcrange): a joint's actuatorfrcrange would clamp the grip's actuator force
  with them, since the grip tendon acts on the wrist hinge too.

  Per-subject values (hand inertia, wrist stiffness and damping, grip stiffness and damping
  in the grip actuator's bias, co-contraction stiffness and damping, the muscles' torque limit)
  are placeholders (1 for inertias and limits, 0 for springs and dampers), set by build_model()
  and wristsim.sim.model.set_subject_parameters() as for scene.xml.
-->
<mujoco model="wrist_rig open scene">
  <include file="wrist_rig.xml"/>

  <!-- no geom collides (contype = conaffinity = 0 everywhere): skipping collision detection
       changes nothing but the cost (about 10 % of a step) -->
  <option>
    <flag contact="disable"/>
  </option>

  <default>
    <default class="subject">
      <joint type="hinge" axis="0 0 -1" pos="0 0 0" limited="false"/>
      <geom contype="0" conaffinity="0" group="1" material="skin"/>
      <default class="muscle">
        <!-- on the tendon "wrist" (length q_w): a positive ctrl turns the hand in +q -->
        <motor gear="1" ctrllimited="false"/>
      </default>
      <default class="cocontraction">
        <!-- force = ctrl (gainprm[0] + gainprm[1] q_w + gainprm[2] qdot_w) = -a (K_c q_w +
             B_c qdot_w); gainprm = (0, -K_c, -B_c) per subject (placeholders 0) -->
        <general gear="1" ctrllimited="false" gaintype="affine" gainprm="0 0 0"
                 biastype="none"/>
      </default>
      <default class="grip">
        <!-- force = biasprm[1] q_g + biasprm[2] qdot_g = -k_g q_g - b_g qdot_g, no control:
             biasprm = (0, -k_g, -b_g) per subject (placeholders 0) -->
        <general gear="1" ctrllimited="false" gaintype="fixed" gainprm="0"
                 biastype="affine" biasprm="0 0 0"/>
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

    <!-- the forearm, strapped to the rig's support: fixed (no joint); its inertia moves
         nothing -->
    <body name="forearm" childclass="subject" pos="0 0 0.01">
      <inertial pos="0 0 0" mass="1.2" diaginertia="3.7e-2 3.7e-2 3.7e-2"/>
      <geom name="forearm" type="capsule" size="0.03" fromto="-0.02 0 0.05 -0.26 0 0.05"
            material="sleeve"/>
      <!-- hand with fingers flexed around the handle: placeholder izz = hand inertia -->
      <body name="hand">
        <inertial pos="0 0 0" mass="0.45" diaginertia="1 1 1"/>
        <!-- passive wrist (relaxed): placeholders (per subject) -->
        <joint name="wrist" stiffness="0" damping="0"/>
        <geom name="palm" type="box" size="0.05 0.012 0.04" pos="0.05 0 0.05"/>
        <geom name="fingers" type="capsule" size="0.012 0.03" pos="0.095 0 0.05"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- q_g = hand angle - handler angle -->
    <fixed name="grip">
      <joint joint="wrist" coef="-1"/>
      <joint joint="motor" coef="-1"/>
    </fixed>
    <!-- q_w = hand angle (the forearm is fixed); the muscles' saturation: placeholder +-1 -->
    <fixed name="wrist" actuatorfrclimited="true" actuatorfrcrange="-1 1">
      <joint joint="wrist" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="muscle" class="muscle" tendon="wrist"/>
    <general name="cocontraction" class="cocontraction" tendon="wrist"/>
    <!-- the grip and palm soft tissue between handle and hand -->
    <general name="grip" class="grip" tendon="grip"/>
  </actuator>

  <sensor>
    <!-- the grip's force on the hand [Nm]; the handler carries minus it -->
    <actuatorfrc name="grip_force" actuator="grip"/>
  </sensor>
</mujoco>
