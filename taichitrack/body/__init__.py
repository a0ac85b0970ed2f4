"""The body: subject measurements, the camera, the CPC kinematic model and its geometry."""
