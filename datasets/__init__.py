"""Capture and dataset formats, and the synthetic sensor rig."""
