"""Unit factors for reports: multiply an SI value by one of these to show it in the named unit.

graphcal computes in SI (m, rad, N m) everywhere; only reports show mm, um,
mrad, urad and ppm, always labelled.
"""

#: Metres to millimetres and to micrometres.
MM = 1e3
UM = 1e6
#: Radians to milliradians and to microradians.
MRAD = 1e3
URAD = 1e6
#: A ratio to parts per million.
PPM = 1e6
