"""Rig-log analysis: the movement-log format (reader and writer), per-movement statistics,
identification, replay, calibration of subjects, prediction, and synthetic logs with known truth."""
