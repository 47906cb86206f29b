"""Sensor calibration, LiDAR projection and early fusion."""
