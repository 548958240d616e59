"""hardware: the rig over CAN (EPOS 24/5 drive, ATI Net CAN OEM sensor), its emulated devices,
the fixed-rate loop, the safety supervisor and the rig evaluator."""
