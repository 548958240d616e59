<!--
  wrist_rig: the 1-DOF wrist rehabilitation robot (motor, 3.5:1 gearbox, flange torque sensor,
  handler), after Lahr et al. (the robot of Andrade et al. 2018). Rig only; scene.xml adds the
  subject's hand and forearm.

  Units: SI, angles in radians, everything at the handler axis unless a comment says "motor side".

  Placeholders. The values that models/params/rig.toml and models/params/task.toml hold (gear
  ratio, rotor inertia, handler inertia, damping, Coulomb friction, range of motion, drive torque
  limit, time step) are NOT written here: the attributes marked "placeholder" carry neutral values
  (1 for ratios and inertias, 0 for dissipation) and wristsim.model.build_model() overwrites them
  through mujoco.MjSpec from the validated config before compiling. Compile this file through
  build_model(cfg, "rig"); loaded directly it is a unit-inertia, lossless stand-in.

  Kinematic tree (why: README.md, "Where the torque sensor sits"):
    world -> shaft (hinge "motor": gearbox output; rotor inertia, damping and friction are on
             this joint and its actuator, i.e. behind the sensor; the body itself is massless)
          -> handler (no joint: welded to the shaft; carries the handler inertia, the "flange"
             site with the "flange_torque" sensor, and the "grip_mount" site where scene.xml's hand
             hangs)
-->
<mujoco model="wrist_rig">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- The time step is set from sim.timestep by the builder; the integrator is MuJoCo's default
       semi-implicit Euler (joint damping integrated implicitly). -->
  <option integrator="Euler"/>

  <default>
    <default class="wrist_rig">
      <!-- every joint of the model turns about the common vertical axis (the wrist's
           flexion/extension axis); gravity is along it, so no body's weight makes a torque -->
      <joint type="hinge" axis="0 0 1" pos="0 0 0"/>
      <!-- visual-only geometry: no contacts, no mass (inertiafromgeom="false") -->
      <geom contype="0" conaffinity="0" group="2"/>
      <site group="4" size="0.004" rgba="1 0.2 0.2 1"/>
      <default class="motor_joint">
        <!-- placeholders: damping = rig.damping, frictionloss = rig.coulomb_friction,
             range = +-rig.range_of_motion -->
        <joint limited="true" range="-3.14159 3.14159" damping="0" frictionloss="0"/>
      </default>
      <default class="drive">
        <!-- placeholders: gear = rig.gear_ratio, armature = rig.rotor_inertia (motor side; MuJoCo
             adds gear^2 * armature to the joint's inertia), ctrlrange = +-torque_constant *
             current_limit (motor side). ctrl is the motor-side torque [Nm]. -->
        <motor gear="1" armature="0" ctrllimited="true" ctrlrange="-1 1"/>
      </default>
      <default class="housing">
        <geom material="housing"/>
      </default>
      <default class="moving">
        <geom material="handler"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="housing" rgba="0.35 0.37 0.40 1"/>
    <material name="handler" rgba="0.85 0.55 0.15 1"/>
    <material name="marker" rgba="0.15 0.35 0.85 1"/>
  </asset>

  <worldbody>
    <!-- fixed housing: motor and gearbox (visual only) -->
    <body name="housing" childclass="wrist_rig">
      <geom name="motor_case" class="housing" type="cylinder" size="0.03 0.06" pos="0 0 -0.1"/>
      <geom name="gearbox_case" class="housing" type="cylinder" size="0.035 0.02"
            pos="0 0 -0.025"/>
    </body>

    <!-- gearbox output shaft: massless; its hinge carries everything behind the sensor -->
    <body name="shaft" childclass="wrist_rig">
      <joint name="motor" class="motor_joint"/>
      <geom name="shaft" class="moving" type="cylinder" size="0.008 0.005" pos="0 0 0.0"/>

      <!-- handler: welded to the shaft through the torque sensor (no joint) -->
      <body name="handler" pos="0 0 0.01">
        <!-- placeholder: diaginertia z = rig.handler_inertia (builder); the mass is at the axis,
             so it adds no inertia about z -->
        <inertial pos="0 0 0" mass="0.2" diaginertia="1 1 1"/>
        <site name="flange" pos="0 0 0"/>
        <site name="grip_mount" pos="0 0 0"/>
        <geom name="flange_plate" class="moving" type="cylinder" size="0.02 0.004"/>
        <geom name="handler_arm" class="moving" type="box" size="0.045 0.01 0.004"
              pos="0.045 0 0"/>
        <geom name="handle" class="moving" type="cylinder" size="0.015 0.05"
              pos="0.08 0 0.05"/>
        <geom name="pointer" type="box" size="0.002 0.002 0.002" pos="0.1 0 0"
              material="marker"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="motor" class="drive" joint="motor"/>
  </actuator>

  <sensor>
    <!-- torque the shaft applies to the handler's subtree, in the flange frame (z = axis) -->
    <torque name="flange_torque" site="flange"/>
  </sensor>

  <keyframe>
    <!-- all joints at zero (handler centred), motor off; no qpos given, so the same keyframe
         serves scene.xml, which adds joints -->
    <key name="home"/>
  </keyframe>
</mujoco>
