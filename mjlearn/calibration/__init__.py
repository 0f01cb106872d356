"""Calibration: a robot's parameters identified from its flight logs through its MJCF, and the
identified robot (a twin) written as an MJCF every verb can fly."""
