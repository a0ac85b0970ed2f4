"""Measurement models: how well a hypothesised posture explains the sensors and the camera."""
