"""Joint dynamics: clamping (spring constants, backlash) and friction (eq. 3.6) fits."""
