"""Calibrations built from the geometry, vision and robot cores."""
