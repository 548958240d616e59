"""Rerun: the logger of runs and movements, its axes and ticks, and the web-viewer server."""
