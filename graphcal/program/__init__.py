"""Measurement programs (thesis 4.2): spirals and transport paths, tracking IK, RAPID export."""
