"""Illustrative values the simulations use (plain data, cheap to import; not measured).

:data:`FRICTION_VALUES` is the simulated joints' friction (thesis eq. 3.6, motor side), one row
``Fc, Fs (N m), vs (rad/s), alpha, Fv (N m s/rad)`` per joint; :data:`graphcal.simulation.dynamics.DEFAULT_FRICTION`
holds the same rows as ``FrictionParameters``. Kept here so that a simulation with friction does not import the
friction fit (pandas, scipy, matplotlib).
"""

from __future__ import annotations

FRICTION_VALUES: tuple[tuple[float, float, float, float, float], ...] = (
    (0.40, 0.20, 8.0, 1.0, 1.5e-3),
    (0.45, 0.25, 6.0, 1.2, 1.8e-3),
    (0.30, 0.15, 6.0, 1.0, 1.2e-3),
    (0.12, 0.06, 10.0, 0.8, 4.0e-4),
    (0.10, 0.05, 10.0, 1.5, 3.0e-4),
    (0.05, 0.03, 12.0, 1.0, 1.5e-4),
)
