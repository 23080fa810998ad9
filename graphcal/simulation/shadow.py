"""A shadow-robot simulator that writes datasets in the graphcal contract.

The shadow robot (thesis 4.2) is the nominal model plus chosen or random
parameter errors. For each target on the ball-bar sphere the nominal robot
is commanded there (numerical IK with a random wrist, so the tool
re-orients from pose to pose); the shadow robot, tied to the fixture by the
rod, then makes the least joint motion that puts its own tool ball exactly
on the sphere. Its joint positions plus Gaussian encoder noise are the
readings. The truth (true DH, rod length, fixture centres, true joints)
goes to ``truth.json`` and ``truth_poses.csv`` beside the dataset.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from graphcal.data.compliance import FRICTION_KEYS
from graphcal.data.dataset import EXPERIMENT, POSES, Dataset
from graphcal.data.write import poses_text, write_dataset
from graphcal.errors import GraphcalError, param
from graphcal.robot.files import load_robot, looks_like_path
from graphcal.robot.geometry import default_setup
from graphcal.robot.gravity import deflection, friction_torque, motor_torques
from graphcal.robot.model import RobotModel, default_fixed, is_angle
from graphcal.simulation.defaults import FRICTION_VALUES
from graphcal.simulation.encoders import quantise
from graphcal.simulation.positioner import StationPlan, plan_stations
from graphcal.simulation.reach import reach_socket, reach_sphere
from graphcal.units import JOINT_NOISE, POSITION, ROD

#: noise_sigma (rad) written for a noise-free simulation (far below any encoder's resolution).
NOISE_FREE_SIGMA = 1e-9

#: Thesis Table 4.1: errors introduced in the IRB140 simulation (m).
THESIS_TABLE_4_1 = {"a1": 162e-6, "a2": 324e-6, "a3": 68e-6, "d4": 631e-6, "d6": 268e-6}

#: Thesis Table 5.2: errors identified on the real IRB140 without dynamics,
#: known rod (lengths in m, angles in rad; the thesis prints um and mrad).
THESIS_TABLE_5_2 = {
    "a1": -907.40e-6, "a2": 260.14e-6, "a3": -573.76e-6, "a4": -147.74e-6, "a5": -7.66e-6, "a6": -73.19e-6,
    "alpha1": 0.50e-3, "alpha2": -0.91e-3, "alpha3": -0.58e-3, "alpha4": -0.70e-3, "alpha5": 0.10e-3,
    "d2": -41.61e-6, "d4": 924.68e-6, "d6": 314.99e-6,
    "theta2": 2.99e-3, "theta3": -2.07e-3, "theta4": -1.34e-3,
}  # fmt: skip

#: Thesis Table 5.2's fixture deviation from the rough guess (x, y, z), m.
THESIS_TABLE_5_2_FIXTURE = (2368.26e-6, 1719.73e-6, -7996.23e-6)


def errors_from_spec(spec: str | Mapping[str, float]) -> dict[str, float] | None:
    """Shadow-robot errors from the command line's ``--errors``: ``random`` (None: draw them),
    ``none``, ``thesis-4.1``, ``thesis-5.2``, or a ``{name: value}`` mapping (m, rad)."""
    named = {"random": None, "none": {}, "thesis-4.1": THESIS_TABLE_4_1, "thesis-5.2": THESIS_TABLE_5_2}
    if isinstance(spec, str):
        chosen = named[spec]
        return None if chosen is None else dict(chosen)
    return dict(spec)


def random_errors(
    model: RobotModel,
    rng: np.random.Generator,
    length_sigma: float = 3e-4,
    angle_sigma: float = 5e-4,
    exclude: Sequence[str] | None = None,
) -> dict[str, float]:
    """Gaussian errors (m, rad) for every joint parameter (DH, or a URDF chain's origins) not in ``exclude``.

    ``exclude`` defaults to the model's default fixed set, so the errors are
    ones an identification with default options can see; a URDF chain, whose
    fixed set is chosen from the data, gets errors on every joint origin.
    """
    if exclude is None:
        exclude = () if model.chain.fixed_from_data else default_fixed(model)
    out = {}
    for name in model.joint_parameter_names:
        if name in exclude:
            continue
        out[name] = float(rng.normal(0.0, angle_sigma if is_angle(name) else length_sigma))
    return out




@dataclass(frozen=True)
class SimulationSpec:
    """What to simulate. Lengths in m, angles in rad.

    ``errors`` None draws random errors (``random_errors``) from ``seed``;
    ``fixtures`` None uses :func:`default_setup`'s centre. ``fixture_guess_error``
    is the std (m) of the rough fixture guess written to experiment.toml;
    ``fixture_guess_offset`` overrides it with a fixed offset (true - guess).
    ``cap_angle`` is the half angle (rad) of the cap of the sphere, around
    +z, that targets are drawn from. ``distance_sigma`` (m), with several
    fixtures, writes a ``[[fixture_distance]]`` between consecutive fixtures:
    the true distance plus Gaussian noise of that std. ``gravity`` deflects
    the joints by the robot's lumped-mass gravity torques through its spring
    constants (:mod:`graphcal.robot.gravity`): the readings become
    ``q_true + tau_motor k / G + noise`` and the motor torques (plus
    ``torque_noise`` N m) go to ``tau1..taun``; ``write_dynamics`` adds the
    ``[dynamics]`` block (with ``spring_constant_sigma`` and
    ``torque_sigma`` when given) so the loader applies eq. 5.1. ``limit_margin`` keeps the true joints
    that far (rad) inside the limits.
    """

    robot: str = "irb140"
    n_poses: int = 500
    noise: float | tuple[float, ...] = 1e-4
    seed: int = 1
    errors: Mapping[str, float] | None = None
    fixtures: tuple[tuple[float, float, float], ...] | None = None
    rod_length: float | None = None
    rod_length_known: bool = True
    rod_length_sigma: float | None = None
    fixture_guess_error: float = 3e-3
    fixture_guess_offset: tuple[float, float, float] | None = None
    cap_angle: float = 1.5
    limit_margin: float = 0.02
    fixed: tuple[str, ...] | None = None
    distance_sigma: float | None = None
    gravity: bool = False
    torque_noise: float = 0.0
    write_dynamics: bool = True
    spring_constant_sigma: tuple[float, ...] | None = None
    #: a URDF robot's tip link (the ball) and base link (None: the URDF's root)
    tip: str | None = None
    base: str | None = None
    #: a URDF robot's link masses by link name from a built-in robot, robot TOML or URDF (written to the
    #: dataset as ``inertials``; a file by its absolute path)
    inertials: str | None = None
    #: "sphere" (ball-bar, the default) or "socket": the ball seated in every fixture, off its centre by
    #: ``seat_sigma`` (m) per axis at random
    fixture_kind: str = "sphere"
    seat_sigma: float = 0.0
    #: with ``gravity``: the robot records while moving, each joint at ``joint_speed`` times U(0.2, 1) rad/s
    #: (one direction), and the torques hold the friction of eq. 3.6 at the motor velocity
    #: (:data:`graphcal.simulation.dynamics.DEFAULT_FRICTION`); ``dq1..dqn`` go to poses.csv and, with
    #: ``write_friction``, the true friction to a ``[friction]`` block
    friction: bool = False
    joint_speed: float = 0.05
    write_friction: bool = True
    #: the encoders resolve this, rad (0: exact readings): every reading is rounded to a multiple of it,
    #: written as ``[joints] quantum``, whose variance ``quantum**2 / 12`` the loader adds to the noise
    quantum: float = 0.0
    #: an external positioner (a built-in name or a positioner TOML path) carrying the one gimbal at
    #: ``gimbal`` (m, in its last frame) to ``stations`` (readings, rad; None: a default grid), the poses
    #: shared among them; ``positioner_errors`` (None: random on its free parameters) make the true
    #: positioner, ``positioner_noise`` (rad) its encoders' noise
    positioner: str | None = None
    stations: tuple[tuple[float, ...], ...] | None = None
    gimbal: tuple[float, float, float] = (0.15, 0.0, 0.10)
    positioner_errors: Mapping[str, float] | None = None
    positioner_noise: float = 0.0


@dataclass(frozen=True, eq=False)
class Simulation:
    """A simulated experiment, in memory; :meth:`write` makes it a dataset.

    ``q_true`` (N, n) rad are the shadow robot's joints, on the sphere to
    ``sphere_residual`` (N,) m; ``q_measured`` adds the encoder noise.
    """

    spec: SimulationSpec
    nominal: RobotModel
    true: RobotModel
    errors: Mapping[str, float]
    rod_length: float
    fixtures: Mapping[int, tuple[float, float, float]]
    fixture_guess: Mapping[int, tuple[float, float, float]]
    noise_sigma: np.ndarray
    q_true: np.ndarray
    q_measured: np.ndarray
    fixture_id: np.ndarray
    sphere_residual: np.ndarray
    distances: tuple[tuple[int, int, float, float], ...] = ()
    torques: np.ndarray | None = None
    extra_truth: Mapping[str, object] = field(default_factory=dict)
    #: joint velocities (N, n) rad/s at the recorded poses (``spec.friction``)
    velocities: np.ndarray | None = None
    #: at fine points (a program's poses, at rest): the sign of each joint's last motion (N, n), whose
    #: stiction the torques hold; written as the columns ``approach1..approachn``
    approach: np.ndarray | None = None

    @property
    def _inertials(self) -> str | None:
        """``inertials`` as the dataset names it: a file by its absolute path."""
        given = self.spec.inertials
        return str(Path(given).resolve()) if given is not None and looks_like_path(given) else given
    #: with ``spec.positioner``: its stations and truth, and the readings ``e`` (N, m) rad true and recorded
    stations: StationPlan | None = None
    e_true: np.ndarray | None = None
    e_measured: np.ndarray | None = None

    @property
    def input_files(self) -> list[Path]:
        """The files this simulation was made from (its robot file; none for a built-in robot)."""
        return [Path(self.spec.robot)] if looks_like_path(self.spec.robot) else []

    def experiment(self) -> dict:
        """The experiment.toml content as a dict."""
        ballbar: dict[str, object] = {
            "rod_length": self.rod_length,
            "rod_length_known": self.spec.rod_length_known,
        }
        if self.spec.rod_length_sigma is not None:
            ballbar["rod_length_sigma"] = self.spec.rod_length_sigma
        # noise-free simulations still write a positive sigma: the noise model needs one
        noise = np.maximum(self.noise_sigma, NOISE_FREE_SIGMA).tolist()
        sockets = self.spec.fixture_kind == "socket"
        out: dict[str, object] = {
            "robot": self.spec.robot,
            **{k: v for k, v in (("tip", self.spec.tip), ("base", self.spec.base), ("inertials", self._inertials))
               if v is not None},
            **({} if sockets else {"ballbar": ballbar}),
            "joints": {"noise_sigma": noise[0] if len(set(noise)) == 1 else noise,
                       **({"quantum": self.spec.quantum} if self.spec.quantum else {})},
            "fixture": [{"id": i, "centre": list(c), **({"kind": "socket"} if sockets else {})}
                        for i, c in self.fixture_guess.items()],
        }
        if self.distances:
            out["fixture_distance"] = [
                {"between": [a, b], "distance": d, "sigma": sd} for a, b, d, sd in self.distances
            ]
        if self.torques is not None and self.spec.write_dynamics:
            dyn: dict[str, object] = {
                "spring_constant": list(self.nominal.spring_constant or ()),
                "gear_ratio": list(self.nominal.gear_ratio or ()),
            }
            if self.spec.spring_constant_sigma is not None:
                dyn["spring_constant_sigma"] = list(self.spec.spring_constant_sigma)
            if self.spec.torque_noise:
                dyn["torque_sigma"] = self.spec.torque_noise
            out["dynamics"] = dyn
            if self.velocities is not None and self.spec.write_friction:
                params = default_friction(self.nominal.n_joints)
                out["friction"] = {k: params[:, i].tolist() for i, k in enumerate(FRICTION_KEYS)}
        if self.spec.fixed is not None:
            out["identification"] = {"fixed": list(self.spec.fixed)}
        if self.stations is not None:
            out["positioner"] = {"model": self.spec.positioner,
                                 **({"noise_sigma": self.spec.positioner_noise} if self.spec.positioner_noise else {})}
        return out

    def truth(self) -> dict:
        """The truth.json content."""
        return {
            "robot": self.spec.robot,
            "seed": self.spec.seed,
            "n_poses": int(self.q_true.shape[0]),
            **({} if not self.true.chain.dh_table else {"dh": self.true.dh.tolist(),
                                                          "dh_nominal": self.nominal.dh.tolist()}),
            "errors": dict(self.errors),
            "rod_length": self.rod_length,
            "fixtures": {str(i): list(c) for i, c in self.fixtures.items()},
            "fixture_kind": self.spec.fixture_kind,
            "noise_sigma": self.noise_sigma.tolist(),
            "sphere_residual_max": float(np.max(np.abs(self.sphere_residual))),
            "gravity": bool(self.spec.gravity),
            "model": self.true.model_block(),
            **({} if self.stations is None else {"positioner": self.stations.truth(self.spec.positioner_noise)}),
            **self.extra_truth,
        }

    def dataset(self, exact: bool = False, path: Path | str | None = None) -> Dataset:
        """The simulated dataset in memory, checked as the loader checks a directory: the readings
        (``exact``: the true joints, no noise), the fixture ids, torques and velocities, with
        :meth:`experiment`; its robot is :attr:`nominal` (with a program's own tool, when it has one);
        ``path`` is the directory it names (nothing is written)."""
        q = self.q_true if exact else self.q_measured
        extra = None if self.approach is None else {
            f"approach{j + 1}": tuple(str(int(v)) for v in self.approach[:, j]) for j in range(self.approach.shape[1])}
        e = self.e_true if exact else self.e_measured
        return Dataset.from_arrays(self.experiment(), q, self.fixture_id, self.torques, self.velocities, extra,
                                   robot=self.nominal, path=path, e=e)

    def poses_csv(self) -> str:
        """poses.csv text: q1..qn (rad), with several fixtures the fixture id, then torques and velocities."""
        return poses_text(self.dataset())

    def truth_csv(self) -> str:
        """truth_poses.csv text: the shadow robot's true joints (rad) and fixture id."""
        n = self.nominal.n_joints
        lines = [",".join([f"q{i + 1}" for i in range(n)] + ["fixture"])]
        for k in range(self.q_true.shape[0]):
            lines.append(",".join([repr(float(v)) for v in self.q_true[k]] + [str(int(self.fixture_id[k]))]))
        return "\n".join(lines) + "\n"

    def write(self, outdir: Path | str, overwrite: bool = False, inputs: Iterable[Path | str] = ()) -> Path:
        """Write the dataset (experiment.toml, poses.csv) and the truth, atomically.

        ``outdir`` may not be, hold or lie inside the robot file or any of ``inputs`` (the files the
        simulation was made from, such as its programs); with ``overwrite`` it replaces only a dataset.
        """
        outdir = Path(outdir)
        named = load_robot(self.spec.robot, tip=self.spec.tip, base=self.spec.base, inertials=self.spec.inertials)
        if tuple(named.tool) != tuple(self.nominal.tool):
            raise GraphcalError(f"{outdir}: the simulated robot has tool {list(self.nominal.tool)} m and the robot "
                                f"'{self.spec.robot}' the dataset would name has {list(named.tool)} m; simulated "
                                "for a program's own tool, it is for memory only (Simulation.dataset)")
        try:  # a dataset graphcal cannot load is never written
            dataset = self.dataset(path=outdir)
        except GraphcalError as exc:
            raise GraphcalError(f"{outdir}: the simulated dataset would not load: {exc}") from None
        files: dict[str, str | Path] = {}
        copied = _robot_file_name(self.spec.robot)
        if copied is not None:  # the dataset carries its robot: it loads from anywhere
            files[copied] = Path(self.spec.robot)
            dataset = replace(dataset, config={**dataset.config, "robot": copied}, robot_spec=copied)
        if self.stations is not None and looks_like_path(self.spec.positioner):  # carried, as the robot file is
            files["positioner.toml"] = Path(self.spec.positioner)
            dataset = replace(dataset, config={**dataset.config,
                                               "positioner": {**dataset.config["positioner"],
                                                              "model": "positioner.toml"}})
        files["truth.json"] = json.dumps(self.truth(), indent=2) + "\n"
        files["truth_poses.csv"] = self.truth_csv()
        return write_dataset(dataset, outdir, overwrite=overwrite, inputs=[*self.input_files, *inputs],
                             comment="Simulated by graphcal (shadow robot); the truth is in truth.json.", files=files)


def default_friction(n_joints: int) -> np.ndarray:
    """The simulated joints' friction (:data:`graphcal.simulation.defaults.FRICTION_VALUES`), (n_joints, 5):
    ``Fc, Fs, vs, alpha, Fv`` per joint."""
    return np.array(FRICTION_VALUES[:n_joints], dtype=float)


def _robot_file_name(robot: str) -> str | None:
    """The name a robot TOML or URDF file (not a built-in name) gets inside the dataset, or None."""
    if not looks_like_path(robot):
        return None
    source = Path(robot)
    return (source.name if source.name not in (EXPERIMENT, POSES, "truth.json", "truth_poses.csv")
            else "robot" + source.suffix)


def check_simulation_values(spec: SimulationSpec, n_joints: int) -> np.ndarray:
    """Refuse values no simulation can use, in one line naming the option (before any random draw).

    Returns the encoder noise per joint, (n_joints,) rad.
    """
    noise = np.atleast_1d(np.asarray(spec.noise, dtype=float))
    if noise.size not in (1, n_joints):
        raise GraphcalError(f"{param('noise')} needs one value or {n_joints} (one per joint), got {noise.size}")
    if not np.all(np.isfinite(noise)):
        raise GraphcalError(f"{param('noise')} must be finite")
    if np.any(noise < 0):
        raise GraphcalError("encoder noise must not be negative")
    for j, value in enumerate(noise if len(set(noise.tolist())) > 1 else noise[:1]):
        if value > 0:  # zero: a noise-free simulation
            JOINT_NOISE.check(value, f"noise[{j + 1}]" if noise.size > 1 else "noise")
    _check_set_up_values(spec)
    return np.broadcast_to(noise, (n_joints,)).copy()


def _check_set_up_values(spec: SimulationSpec) -> None:
    """The set-up, seed, dynamics and encoder values of ``spec``, each in one line naming it."""
    if spec.rod_length is not None:
        ROD.check(spec.rod_length, "rod_length")
    for k, centre in enumerate(spec.fixtures or ()):
        for axis, value in zip("xyz", centre, strict=True):
            POSITION.check(value, f"fixtures[{k + 1}] {axis}")
    if spec.seed is not None and int(spec.seed) < 0:
        raise GraphcalError(f"{param('seed')} must be zero or more, got {spec.seed}")
    if not (np.isfinite(spec.torque_noise) and spec.torque_noise >= 0):
        raise GraphcalError(f"{param('torque_noise')} must be zero or more (N m), got {spec.torque_noise}")
    if spec.friction and not spec.gravity:
        raise GraphcalError(f"{param('friction')} puts friction into the motor torques: it needs {param('gravity')} "
                            "(the torques)")
    if spec.friction and not (np.isfinite(spec.joint_speed) and spec.joint_speed > 0):
        raise GraphcalError(f"{param('joint_speed')} must be positive (rad/s), got {spec.joint_speed}")
    if not (np.isfinite(spec.quantum) and spec.quantum >= 0):
        raise GraphcalError(f"{param('quantum')} must be zero or more (rad), got {spec.quantum}")
    if spec.quantum:
        JOINT_NOISE.check(spec.quantum, param("quantum"))
    if spec.distance_sigma is not None and not (np.isfinite(spec.distance_sigma) and spec.distance_sigma > 0):
        raise GraphcalError(f"{param('distance_sigma')} must be positive (m), got {spec.distance_sigma}")


#: Peak memory of a simulation per pose, bytes: the IK batches that put the ball on the sphere (three
#: candidates per pose still to find) and the dataset's text, for a robot of up to 7 joints.
BYTES_PER_POSE = 5000


def available_memory() -> int | None:
    """Bytes of memory the system can give a new allocation without swapping (None: unknown)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def check_pose_count(n_poses: int) -> None:
    """Refuse a number of poses whose simulation cannot fit in memory (:data:`BYTES_PER_POSE`)."""
    available = available_memory()
    if available is not None and n_poses * BYTES_PER_POSE > available:
        raise GraphcalError(f"n_poses {n_poses}: simulating them needs about {n_poses * BYTES_PER_POSE / 1e9:.3g} GB "
                            f"of memory and {available / 1e9:.3g} GB are available; simulate at most "
                            f"{available // BYTES_PER_POSE} poses (or several datasets)")


def simulate(spec: SimulationSpec) -> Simulation:
    """Run the shadow-robot simulation described by ``spec`` (seeded, reproducible)."""
    if spec.n_poses < 1:
        raise GraphcalError(f"{param('n_poses')} must be at least 1, got {spec.n_poses}")
    check_pose_count(spec.n_poses)
    nominal = load_robot(spec.robot, tip=spec.tip, base=spec.base, inertials=spec.inertials)
    noise = check_simulation_values(spec, nominal.n_joints)
    if spec.fixed is not None:
        try:
            nominal.check_names(spec.fixed)
        except GraphcalError as exc:
            raise GraphcalError(f"{param('fixed')}: {exc}") from None
    rng = np.random.default_rng(spec.seed)
    errors = dict(random_errors(nominal, rng) if spec.errors is None else spec.errors)
    true = nominal.with_errors(errors)
    centre0, rod0 = default_setup(nominal)
    centres = spec.fixtures if spec.fixtures is not None else (centre0,)
    rod = rod0 if spec.rod_length is None else spec.rod_length
    if rod <= 0:
        raise GraphcalError(f"rod length must be positive, got {rod} m")

    if spec.positioner is not None:
        return _simulate_on_positioner(spec, nominal, true, errors, float(rod), noise, rng)
    counts = [spec.n_poses // len(centres) + (1 if k < spec.n_poses % len(centres) else 0) for k in range(len(centres))]
    q_parts, res_parts, ids = [], [], []
    if spec.fixture_kind not in ("sphere", "socket"):
        raise GraphcalError(f"fixture kind must be 'sphere' or 'socket', got '{spec.fixture_kind}'")
    for fid, (centre, count) in enumerate(zip(centres, counts, strict=True)):
        if spec.fixture_kind == "socket":
            q_true, residual = reach_socket(nominal, true, np.asarray(centre, float), count, rng, spec.limit_margin,
                                            spec.seat_sigma)
        else:
            q_true, residual = reach_sphere(
                nominal, true, np.asarray(centre, float), rod, count, rng, spec.cap_angle, spec.limit_margin
            )
        q_parts.append(q_true)
        res_parts.append(residual)
        ids.append(np.full(count, fid, dtype=int))
    return record(spec, nominal, true, errors, centres, float(rod), noise, np.concatenate(q_parts),
                  np.concatenate(ids), np.concatenate(res_parts), rng)


def _simulate_on_positioner(spec: SimulationSpec, nominal: RobotModel, true: RobotModel, errors: Mapping[str, float],
                            rod: float, noise: np.ndarray, rng: np.random.Generator) -> Simulation:
    """:func:`simulate` with the gimbal on ``spec.positioner``: the poses of each station on its sphere, one
    fixture (the gimbal point in the positioner's last frame), the readings ``e`` of every pose."""
    plan = plan_stations(spec, spec.n_poses, rng)
    q_parts, res_parts = [], []
    for k, (centre, count) in enumerate(zip(plan.centres, plan.counts, strict=True)):
        if count:
            try:
                q_true, residual = reach_sphere(nominal, true, centre, rod, count, rng, spec.cap_angle,
                                                spec.limit_margin)
            except GraphcalError as exc:
                raise GraphcalError(f"positioner station {k + 1} {plan.stations[k].tolist()} rad: {exc}") from None
            q_parts.append(q_true)
            res_parts.append(residual)
    q_true = np.concatenate(q_parts)
    sim = record(spec, nominal, true, errors, [tuple(plan.gimbal)], rod, noise, q_true,
                 np.zeros(q_true.shape[0], dtype=int), np.concatenate(res_parts), rng)
    e_true, e_measured = plan.readings(rng, spec.positioner_noise)
    return replace(sim, stations=plan, e_true=e_true, e_measured=e_measured)


def record(
    spec: SimulationSpec,
    nominal: RobotModel,
    true: RobotModel,
    errors: Mapping[str, float],
    centres: Sequence[Sequence[float]],
    rod: float,
    noise: np.ndarray,
    q_true: np.ndarray,
    fixture_id: np.ndarray,
    sphere_residual: np.ndarray,
    rng: np.random.Generator,
    extra_truth: Mapping[str, object] | None = None,
    approach: np.ndarray | None = None,
) -> Simulation:
    """The shadow robot's encoders record its true joints: one recorder for every simulator.

    The readings are ``q_true`` (N, n) rad plus Gaussian encoder noise
    ``noise`` (n,) rad and, with ``spec.gravity``, the gravity deflection
    (eq. 5.1 through the true robot's spring constants) with motor torques
    (N m, plus ``spec.torque_noise``). Each fixture centre (m) gets a guess
    off by ``spec.fixture_guess_offset`` or a random ``spec.fixture_guess_error``;
    with ``spec.distance_sigma`` the distances between consecutive fixtures
    are measured with that std. Random draws in this order, from ``rng``.

    With ``spec.friction`` the torques hold friction: without ``approach`` the robot records while moving
    (each joint at ``spec.joint_speed`` times U(0.2, 1) rad/s, eq. 3.6 at the motor velocity); with
    ``approach`` (N, n), the sign of each joint's last motion, it records at rest (fine points, ``dq = 0``)
    and the torques hold the stiction ``(Fc + Fs) approach``. With ``spec.quantum`` the readings are
    rounded to multiples of it.
    """
    q_measured = q_true + rng.normal(0.0, 1.0, q_true.shape) * noise
    torques = None
    if spec.gravity:
        tau_motor = motor_torques(true, q_true)
        q_measured = q_measured + deflection(true, tau_motor)
        torques = tau_motor + rng.normal(0.0, spec.torque_noise, tau_motor.shape)

    fixtures = {fid: tuple(float(v) for v in c) for fid, c in enumerate(centres)}
    guess = {}
    for fid, c in fixtures.items():
        offset = (
            np.asarray(spec.fixture_guess_offset)
            if spec.fixture_guess_offset is not None
            else rng.normal(0.0, spec.fixture_guess_error, 3)
        )
        guess[fid] = tuple(float(v) for v in np.asarray(c) - offset)
    distances = []
    if spec.distance_sigma is not None:
        for a in range(len(centres) - 1):
            true_d = float(np.linalg.norm(np.subtract(fixtures[a], fixtures[a + 1])))
            distances.append((a, a + 1, true_d + float(rng.normal(0.0, spec.distance_sigma)), spec.distance_sigma))
    velocities = None
    if spec.gravity and spec.friction and approach is not None:  # at rest: stiction, no draw
        velocities = np.zeros(q_true.shape)
        params = default_friction(q_true.shape[1])
        torques = torques + (params[:, 0] + params[:, 1]) * np.asarray(approach, dtype=float)
    elif spec.gravity and spec.friction:  # drawn last: the other draws stay as they were without friction
        velocities = spec.joint_speed * rng.uniform(0.2, 1.0, q_true.shape)
        motor = velocities * np.asarray(true.gear_ratio)
        params = default_friction(q_true.shape[1])
        torques = torques + np.column_stack([friction_torque(motor[:, j], params[j]) for j in range(q_true.shape[1])])
    if spec.quantum:
        q_measured = quantise(q_measured, spec.quantum)
    return Simulation(
        spec=spec,
        nominal=nominal,
        true=true,
        errors=dict(errors),
        rod_length=float(rod),
        fixtures=fixtures,
        fixture_guess=guess,
        noise_sigma=noise,
        q_true=q_true,
        q_measured=q_measured,
        fixture_id=fixture_id,
        sphere_residual=sphere_residual,
        distances=tuple(distances),
        torques=torques,
        extra_truth=dict(extra_truth or {}),
        velocities=velocities,
        approach=None if velocities is None or approach is None else np.asarray(approach, dtype=int),
    )


