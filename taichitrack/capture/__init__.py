"""Sensor capture: the body-sensor box's wire protocol and serial logs."""
