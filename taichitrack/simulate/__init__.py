"""The simulator: motions, rendered video, synthetic accelerometer frames, whole sessions."""
