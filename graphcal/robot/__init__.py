"""The robot: kinematic models (DH, MDH, Hayati), forward kinematics and Jacobians, inverse kinematics, gravity, built-in robots."""
