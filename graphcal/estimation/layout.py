"""The names of a problem's estimated quantities and their columns in the state variable.

graphcal's factor graph has one Vector variable, the state (see
:mod:`graphcal.estimation.graph`); :class:`Layout` says which quantity is
which column: the free robot parameters, the estimated spring constants,
the free positioner parameters, three coordinates per fixture, then the rod length when it is estimated.
"""

from __future__ import annotations

from dataclasses import dataclass


def fixture_names(fixture_id: int) -> tuple[str, str, str]:
    """``fixture<id>_x``, ``_y``, ``_z``."""
    return tuple(f"fixture{fixture_id}_{a}" for a in "xyz")  # type: ignore[return-value]

def spring_name(joint_index0: int) -> str:
    """``spring<i>``: the name of joint i's spring constant (rad/(N m), motor side)."""
    return f"spring{joint_index0 + 1}"


@dataclass(frozen=True)
class Layout:
    """Which quantities are variables, and their names in covariance order.

    ``free`` are the free geometric parameters and ``compliance`` the
    estimated spring constants; together (:attr:`theta_names`) they are the
    first columns of the state variable ``x0`` (:data:`graphcal.estimation.graph.STATE_KEY`).
    """

    free: tuple[str, ...]
    fixed: tuple[str, ...]
    fixture_ids: tuple[int, ...]
    rod_free: bool
    compliance: tuple[str, ...] = ()
    #: the free parameters of an external positioner (``pos_...``), the last columns of theta
    positioner: tuple[str, ...] = ()

    @property
    def theta_names(self) -> tuple[str, ...]:
        return self.free + self.compliance + self.positioner

    @property
    def n_robot_theta(self) -> int:
        """Columns of theta the robot's chain reads: its free parameters and the spring constants."""
        return len(self.free) + len(self.compliance)

    @property
    def estimated_names(self) -> tuple[str, ...]:
        """Free parameters, spring constants, fixture coordinates, then ``rod_length`` when estimated."""
        names = list(self.theta_names)
        for fid in self.fixture_ids:
            names.extend(fixture_names(fid))
        if self.rod_free:
            names.append("rod_length")
        return tuple(names)

    @property
    def n_state(self) -> int:
        """Size of the state variable."""
        return len(self.theta_names) + 3 * len(self.fixture_ids) + int(self.rod_free)

    def column(self, name: str) -> int:
        """The state column of ``name`` (an estimated name)."""
        return self.estimated_names.index(name)

    def centre_column(self, fixture_id: int) -> int:
        """The state column of ``fixture<id>_x`` (y and z follow)."""
        return len(self.theta_names) + 3 * self.fixture_ids.index(fixture_id)
