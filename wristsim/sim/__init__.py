"""The MuJoCo simulator: the rig model, the batched engine, the sensor, the subjects and their
human model, the task and its metrics, whole movements, and the energy probe."""
