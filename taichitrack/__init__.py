"""taichitrack: 3-D Tai-Chi posture tracking from one webcam and nine accelerometers."""

__version__ = "0.1.0"
