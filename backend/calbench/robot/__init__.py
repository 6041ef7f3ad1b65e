"""Arm models: forward kinematics, Jacobians, inverse kinematics and joint limits."""
