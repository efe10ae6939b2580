"""bluerov: dynamic-positioning case studies of a BlueROV2 in ocean currents."""

__version__ = "0.1.0"

AXES = ("surge", "sway", "yaw")
"""The three controlled axes, in state order (x, y, heading)."""
