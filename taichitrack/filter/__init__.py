"""Particle filters, one per body part, run top-down from the torso to the ends of the limbs."""
