"""Joint dynamics (thesis 3.6): ``data`` (clamping and friction files), ``clamping`` (spring
constants and backlash), ``friction`` (eq. 3.6); ``options`` holds the defaults.
"""
