"""Verification against an external measurement system (thesis 5.5): data, frames, accuracy."""
