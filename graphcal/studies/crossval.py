"""Cross-validation by fixture group: train on some board placements, judge on the others.

Socket data have no external reference, so a calibrated model is judged on
placements it has not seen, by two numbers per held-out placement:

- **consistency**: the rms distance (m) of the predicted ball centres from
  their socket's mean, pooled over the placement's sockets (0 for a perfect
  model: every pose of a socket puts the ball at one point);
- **distortion**: ``| ||mean_0 - mean_1|| - d |`` (m), the error of the
  distance between the two socket means against the measured distance ``d``.

Two references say what the data allow: each placement's **floor** (its
consistency when the same parameters are fitted to it alone; no model of the
family does much better there) and the in-sample consistency of one fit to
all placements. On the MUKCa Panda data the floor is 300 / 182 um and the
all-placements fit 390 / 281 um (mean / median), so held-out scores of a few
hundred um are the set-up's seating and repeatability, not a missing
parameter.

Groups come from ``[[fixture]] group`` (the importer writes the placement's
name there); fixtures without a group form one group each.

``crossval(..., select="block-cv")`` also chooses, per training fold and
from the training placements only, which parameters to hold at nominal
(:func:`select_fixed`): backward elimination scored by leave-a-block-of-
consecutive-poses-out cross-validation inside the training data. One
placement's poses cover one region of the workspace, so the full parameter
set over-fits it; on the MUKCa Panda data this lowers the held-out
consistency trained on one placement from 716 to 641 um (mean) and 526 to
509 um (median), and changes nothing measurable trained on four.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np
import pandas as pd

from graphcal.data.dataset import Dataset
from graphcal.errors import SolveError, param
from graphcal.estimation.generalisation import VERDICTS as GENERALISATION_VERDICTS
from graphcal.estimation.graph import resolve_fixed
from graphcal.estimation.gravity_load import with_gravity_torques
from graphcal.estimation.heldout import HeldOutPrediction, model_error_factors, predict_at
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.solve import solve
from graphcal.progress import progress
from graphcal.protocol import Reportable
from graphcal.robot.kinematics import jacobians, tool_positions
from graphcal.robot.model import RobotModel


def fixture_groups(dataset: Dataset) -> dict[str, tuple[int, ...]]:
    """Group name -> fixture ids, in first-appearance order."""
    out: dict[str, list[int]] = {}
    for f in dataset.fixtures:
        out.setdefault(f.group if f.group is not None else f"fixture{f.id}", []).append(f.id)
    return {g: tuple(ids) for g, ids in out.items()}


def restrict(dataset: Dataset, fixture_ids: tuple[int, ...]) -> Dataset:
    """The dataset limited to the poses, fixtures and distances of ``fixture_ids``."""
    keep = set(fixture_ids)
    part = dataset.subset(np.isin(dataset.fixture_id, list(keep)))
    return replace(
        part,
        fixtures=tuple(f for f in dataset.fixtures if f.id in keep),
        fixture_distances=tuple(d for d in dataset.fixture_distances if set(d.between) <= keep),
    )


def calibrated_joints(result: CalibrationResult, dataset: Dataset) -> np.ndarray:
    """The joints (N, n) rad of ``dataset`` as ``result`` sees them: with its estimated spring constants applied
    (eq. 5.1, ``q_measured - tau / (G k)`` with the estimated ``k``; without torque columns the load is the
    robot's gravity torque, as the solve took it), else ``dataset.q``."""
    if result.layout.compliance and dataset.torques is None:
        dataset = with_gravity_torques(dataset, result.options)
    if not result.layout.compliance or dataset.dynamics is None or dataset.load_torques is None:
        return dataset.q
    k = np.asarray(dataset.dynamics.spring_constant, dtype=float).copy()
    for name in result.layout.compliance:
        k[int(name[6:]) - 1] = result.estimates[result.names.index(name)]
    tau_over_g = np.asarray(dataset.load_torques) / np.asarray(dataset.dynamics.gear_ratio)
    return np.asarray(dataset.q_measured) - tau_over_g * k


def judge(model: RobotModel, dataset: Dataset, fixture_ids: tuple[int, ...],
          q: np.ndarray | None = None) -> tuple[float, float]:
    """(consistency, distortion) in m of ``model`` on the poses of ``fixture_ids`` (joints ``q``, default
    ``dataset.q``)."""
    p = tool_positions(model, dataset.q if q is None else q)
    sq, means = [], {}
    for fid in fixture_ids:
        sel = dataset.fixture_id == fid
        mean = p[sel].mean(axis=0)
        means[fid] = mean
        sq.append(np.sum((p[sel] - mean) ** 2, axis=1))
    consistency = float(np.sqrt(np.mean(np.concatenate(sq))))
    distortion = float("nan")
    for d in dataset.fixture_distances:
        if set(d.between) <= set(fixture_ids):
            a, b = d.between
            distortion = abs(float(np.linalg.norm(means[a] - means[b])) - d.distance)
    return consistency, distortion


SELECT_KINDS = ("block-cv",)


def _point_fit(dataset: Dataset, free: tuple[str, ...], keep: np.ndarray, sigma: float = 3e-4,
               iterations: int = 30) -> RobotModel:
    """Plain isotropic Gauss-Newton fit of ``free`` on the kept socket poses (for the selection only).

    Every residual is ``p(q) - c_f`` (m, all three components, std ``sigma``),
    every fixture centre is free, each fixture distance is a residual with its
    own sigma; the other parameters stay at the dataset's nominal values.
    Rank deficiency is tolerated (minimum-norm steps).
    """
    model = dataset.robot
    fids = sorted(f.id for f in dataset.fixtures if np.any(keep & (dataset.fixture_id == f.id)))
    sel = keep & np.isin(dataset.fixture_id, fids)
    q, col = dataset.q[sel], np.searchsorted(fids, dataset.fixture_id[sel])
    n, k, m = len(q), len(free), 3 * len(fids)
    x = model.parameter_vector(free)
    p = tool_positions(model, q)
    centres = np.array([p[col == i].mean(axis=0) for i in range(len(fids))])
    index = {f: i for i, f in enumerate(fids)}
    dists = [(index[d.between[0]], index[d.between[1]], d.distance, d.sigma)
             for d in dataset.fixture_distances if set(d.between) <= set(fids)]
    rows = (np.arange(n) * 3)[:, None] + np.arange(3)
    for _ in range(iterations):
        jac = jacobians(model.with_parameters(dict(zip(free, x, strict=True))), q, free)
        a = np.zeros((3 * n + len(dists), k + m))
        a[: 3 * n, :k] = jac.parameters.reshape(3 * n, k) / sigma
        a[rows, k + 3 * col[:, None] + np.arange(3)] = -1.0 / sigma
        b = np.concatenate([((jac.position - centres[col]) / sigma).ravel(), np.zeros(len(dists))])
        for r, (i, j, dist, sd) in enumerate(dists):
            d = centres[i] - centres[j]
            norm = np.linalg.norm(d)
            a[3 * n + r, k + 3 * i : k + 3 * i + 3] = d / norm / sd
            a[3 * n + r, k + 3 * j : k + 3 * j + 3] = -d / norm / sd
            b[3 * n + r] = (norm - dist) / sd
        step = np.linalg.lstsq(a, -b, rcond=None)[0]
        x = x + step[:k]
        centres = centres + step[k:].reshape(-1, 3)
        if np.max(np.abs(step)) < 1e-10:
            break
    return model.with_parameters(dict(zip(free, x, strict=True)))


def block_cv_score(dataset: Dataset, free: tuple[str, ...], blocks: int = 5,
                   keep: np.ndarray | None = None) -> float:
    """Inner cross-validation score (m) of fitting ``free`` on ``dataset``'s socket poses.

    Each fixture's poses are cut into ``blocks`` runs of consecutive poses (the
    recording order, so each run is a region of configurations); each run is
    left out in turn, the rest fitted (:func:`_point_fit`), and the left-out
    poses judged by their rms distance from the mean predicted centre of their
    socket's kept poses.
    """
    keep = np.ones(dataset.n_poses, bool) if keep is None else keep
    block = np.full(dataset.n_poses, -1)
    for f in dataset.fixtures:
        idx = np.flatnonzero(keep & (dataset.fixture_id == f.id))
        block[idx] = (np.arange(len(idx)) * blocks) // max(len(idx), 1)
    sq = []
    for b in range(blocks):
        train = keep & (block != b)
        p = tool_positions(_point_fit(dataset, free, train), dataset.q)
        for f in dataset.fixtures:
            own = dataset.fixture_id == f.id
            held = own & keep & (block == b)
            if held.any() and (own & train).any():
                sq.append(np.sum((p[held] - p[own & train].mean(axis=0)) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(sq))))


def select_fixed(dataset: Dataset, options: SolveOptions | None = None, blocks: int = 5,
                 min_free: int = 6) -> tuple[str, ...]:
    """Parameters to hold at nominal in addition to the options' fixed set, chosen from ``dataset`` alone.

    Backward elimination: starting from every parameter the options leave
    free, repeatedly hold at nominal the one whose removal most lowers
    :func:`block_cv_score`; stop when no removal lowers it (or ``min_free``
    remain). Socket fixtures only; the poses in ``options.exclude_rows`` are
    left out.
    """
    if any(f.kind != "socket" for f in dataset.fixtures):
        raise SolveError(f"{dataset.path}: parameter selection by block cross-validation needs socket fixtures only")
    options = SolveOptions() if options is None else options
    fixed = resolve_fixed(dataset.robot, dataset, options)
    current = [n for n in dataset.robot.parameter_names if n not in fixed]
    keep = ~np.isin(dataset.rows, list(options.exclude_rows))
    best = block_cv_score(dataset, tuple(current), blocks, keep)
    while len(current) > min_free:
        score, name = min((block_cv_score(dataset, tuple(c for c in current if c != n), blocks, keep), n)
                          for n in current)
        if score >= best:
            break
        best = score
        current.remove(name)
    return tuple(n for n in dataset.robot.parameter_names if n not in fixed and n not in current)


@dataclass(frozen=True)
class CrossValidation(Reportable):
    """Per fold and held-out group: consistency and distortion of nominal and calibrated models (m).

    ``folds`` (also :meth:`table`) has one row per (fold, held-out group); its ``floor`` column is
    the held-out group's consistency when the same parameters are fitted to
    that group alone (its own poses, in-sample): no model of this parameter
    set does much better on that group (the fit minimises the weighted,
    robust residuals, not exactly this rms), so it bounds what any training
    set can reach there. ``in_sample`` is each group's consistency (m) under one fit
    to all groups together.
    """

    folds: pd.DataFrame
    in_sample: dict[str, float] = field(default_factory=dict)
    #: the fit to all groups: its predicted held-out consistency (:meth:`HeldOutPrediction.to_json`, m) with the
    #: model-error factor measured at the largest training size (median over its rows); empty when not predicted
    predicted_all: dict[str, Any] = field(default_factory=dict)

    def verdict(self) -> tuple[str, str]:
        """(``ok`` / ``doubtful`` / ``poor``, one line saying why) on held-out placements, per training size.

        ``poor``: the calibrated model's mean held-out consistency is worse than the nominal model's at some
        training size; ``doubtful``: some folds are worse than nominal; else ``ok``. The held-out placements
        are measured evidence, so they decide; the training fits' own generalisation checks (``verdict``
        column, a prediction) are counted beside them, with how many of the worse folds they flagged.
        """
        t = self.folds
        worst, parts = "ok", []
        for size, group in t.groupby("train_size"):
            cal, nom = group["consistency"].mean(), group["nominal_consistency"].mean()
            worse = int((group["consistency"] > group["nominal_consistency"]).sum())
            text = (f"trained on {int(size)}: calibrated {cal * 1e6:.1f} um against nominal {nom * 1e6:.1f} um "
                    f"held-out (mean), {worse} of {len(group)} folds worse than nominal")
            if "verdict" in group:
                counts = group.drop_duplicates("train")["verdict"].value_counts()
                text += "; training fits " + ", ".join(f"{int(counts[v])} {v}" for v in GENERALISATION_VERDICTS
                                                       if v in counts)
                flagged = group.loc[group["consistency"] > group["nominal_consistency"], "verdict"]
                if worse:
                    text += f" ({int((flagged != 'ok').sum())} of the {worse} worse folds flagged by their check)"
            if cal > nom:
                worst = "poor"
            elif worse:
                worst = max(worst, "doubtful", key=GENERALISATION_VERDICTS.index)
            parts.append(text)
        return worst, "; ".join(parts)

    def verdict_line(self) -> str:
        verdict, why = self.verdict()
        return f"verdict: {verdict}: {why}"

    def by_train_size(self) -> pd.DataFrame:
        """Mean and median over folds and held-out groups, per training size, in um."""
        t = self.folds
        cols = ["nominal_consistency", "consistency", "floor", "nominal_distortion", "distortion"]
        agg = t.groupby("train_size")[cols].agg(["mean", "median"]) * 1e6
        agg.columns = [f"{c}_{s}_um" for c, s in agg.columns]
        return agg

    def prediction_summary(self) -> pd.DataFrame:
        """Per training size: the median model-error factor and the median observed / predicted held-out
        consistency, calibrated and not (empty for a table without predictions)."""
        t = self.folds
        if "predicted" not in t:
            return pd.DataFrame()
        ratio = pd.DataFrame({"train_size": t["train_size"], "model_error_factor": t["model_error_factor"],
                              "observed_over_predicted": t["consistency"] / t["predicted"],
                              "observed_over_uncalibrated": t["consistency"] / t["predicted_uncalibrated"]})
        return ratio.groupby("train_size").median()

    def table(self) -> pd.DataFrame:
        """One row per (fold, held-out group), m: :attr:`folds`."""
        return self.folds

    def to_json(self) -> dict:
        """Every fold's numbers (NaN as null), the in-sample scores, m, and the verdict."""
        folds = self.folds.astype(object).where(self.folds.notna(), None)  # NaN is not JSON
        verdict, why = self.verdict()
        return {"table": folds.to_dict(orient="records"), "in_sample": self.in_sample,
                "columns": {str(c): str(t) for c, t in self.folds.dtypes.items()},
                "checks": {"generalisation": {"verdict": verdict, "reasons": [why]}},
                **({"predicted_all": self.predicted_all} if self.predicted_all else {})}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CrossValidation:
        """The folds :meth:`to_json` wrote, each column of its recorded type (null: NaN)."""
        columns = dict(data["columns"])
        folds = pd.DataFrame.from_records(data["table"], columns=list(columns))
        for name, dtype in columns.items():
            folds[name] = folds[name].astype(dtype)
        return cls(folds=folds, in_sample={k: float(v) for k, v in data["in_sample"].items()},
                   predicted_all=dict(data.get("predicted_all") or {}))

    def report(self) -> str:
        lines = ["[[Cross-validation]] by fixture group: train on some placements, judge on the others (um)",
                 "    consistency = rms distance of the predicted ball centres from their socket mean; "
                 "distortion = | distance between the socket means - measured distance |",
                 "    floor = the held-out placement fitted to itself (in-sample): about the best any model "
                 "with these parameters can do there"]
        s = self.by_train_size()
        lines.append(f"    {'train on':>8} {'folds':>6} {'nominal cons.':>14} {'calibrated cons. mean/median':>30} "
                     f"{'floor mean/median':>20} {'nominal dist.':>14} {'calibrated dist. mean/median':>30}")
        for k, row in s.iterrows():
            n = int((self.folds["train_size"] == k).sum())
            lines.append(
                f"    {int(k):>8} {n:>6} {row['nominal_consistency_mean_um']:>14.1f} "
                f"{row['consistency_mean_um']:>16.1f} / {row['consistency_median_um']:<11.1f} "
                f"{row['floor_mean_um']:>9.1f} / {row['floor_median_um']:<8.1f} "
                f"{row['nominal_distortion_mean_um']:>14.1f} {row['distortion_mean_um']:>16.1f} / "
                f"{row['distortion_median_um']:<11.1f}"
            )
        for k, row in self.prediction_summary().iterrows():
            lines.append(f"    predicted held-out consistency, train on {int(k)}: model-error factor "
                         f"{row['model_error_factor']:.2f} (median), observed / predicted median "
                         f"{row['observed_over_predicted']:.2f} ({row['observed_over_uncalibrated']:.2f} with the "
                         "covariance alone)")
        if self.predicted_all:
            p = HeldOutPrediction.from_json(self.predicted_all)
            lines.append(f"    one fit to all groups, predicted held-out: {p.text()}")
        if self.in_sample:
            v = np.array(list(self.in_sample.values())) * 1e6
            lines.append(f"    one fit to all {len(v)} groups, judged on each (in-sample): consistency "
                         f"{v.mean():.1f} / {np.median(v):.1f} um (mean/median); "
                         + ", ".join(f"{g} {c * 1e6:.0f}" for g, c in self.in_sample.items()))
        return "\n".join(lines) + "\n"


def folds(groups: list[str], train_size: int) -> list[tuple[str, ...]]:
    """Training sets of ``train_size`` groups: each group once (size 1) or rotating windows."""
    if not 1 <= train_size < len(groups):
        raise SolveError(f"{param('train_size')} {train_size}: needs 1 <= size < {len(groups)} groups")
    return [tuple(groups[(i + j) % len(groups)] for j in range(train_size)) for i in range(len(groups))]


def crossval(dataset: Dataset, train_sizes: tuple[int, ...] = (1,), options: SolveOptions = SolveOptions(),
             select: str | None = None, blocks: int = 5) -> CrossValidation:
    """Train on every fold of each size, judge every held-out group.

    ``select="block-cv"`` chooses, per fold and from its training placements
    only, extra parameters to hold at nominal (:func:`select_fixed` with
    ``blocks``); the table's ``selected_fix`` column lists them. The floor of
    each group and the all-groups fit use ``options`` without selection.
    """
    if select is not None and select not in SELECT_KINDS:
        raise SolveError(f"select must be one of {', '.join(SELECT_KINDS)} or None, got '{select}'")
    groups = fixture_groups(dataset)
    names = list(groups)
    if len(names) < 2:
        raise SolveError(f"{dataset.path}: cross-validation needs at least two fixture groups")

    def part_of(train: tuple[str, ...]) -> Dataset:
        return restrict(dataset, tuple(i for g in train for i in groups[g]))

    def fit(train: tuple[str, ...], extra: tuple[str, ...] = ()) -> CalibrationResult:
        result = solve(part_of(train), replace(options, fix=tuple(options.fix) + extra) if extra else options)
        if not result.status.ok:
            raise SolveError(f"{dataset.path}: training on {', '.join(train)}: {result.message}")
        return result

    all_folds = [(size, train) for size in train_sizes for train in folds(names, size)]
    with progress(f"crossval {dataset.name}", total=len(names) + 1 + len(all_folds), unit="fit") as bar:
        alone = {}
        for g in names:
            alone[g] = fit((g,))
            bar.update(1)
        floor = {g: judge(alone[g].identified, dataset, groups[g], calibrated_joints(alone[g], dataset))[0]
                 for g in names}
        together = fit(tuple(names))
        bar.update(1)
        q_together = calibrated_joints(together, dataset)
        in_sample = {g: judge(together.identified, dataset, groups[g], q_together)[0] for g in names}
        nominal_of = {g: judge(dataset.robot, dataset, groups[g]) for g in names}  # the same in every fold
        records = []
        for size, train in all_folds:
            extra = select_fixed(part_of(train), options, blocks) if select else ()
            result = alone[train[0]] if size == 1 and not extra else fit(train, extra)
            bar.update(1)
            q_result = calibrated_joints(result, dataset)  # once per fold: every held-out group reads it
            for test in names:
                if test in train:
                    continue
                nominal = nominal_of[test]
                calibrated = judge(result.identified, dataset, groups[test], q_result)
                predicted = predict_at(result, dataset, np.flatnonzero(np.isin(dataset.fixture_id, groups[test])))
                records.append({
                    "train_size": size, "train": "+".join(train), "test": test, "status": result.status,
                    "verdict": result.generalisation.verdict,
                    "nominal_consistency": nominal[0], "consistency": calibrated[0], "floor": floor[test],
                    "nominal_distortion": nominal[1], "distortion": calibrated[1],
                    "selected_fix": ",".join(extra),
                    "predicted_noise": predicted.noise, "predicted_parameter": predicted.parameter,
                })
    table = with_predictions(pd.DataFrame.from_records(records))
    predicted_all: dict[str, Any] = {}
    if together.held_out is not None:
        largest = table[table["train_size"] == table["train_size"].max()]["model_error_factor"].median()
        if np.isfinite(largest):
            predicted_all = together.held_out.calibrated(
                largest, f"crossval, trained on {int(table['train_size'].max())}").to_json()
    return CrossValidation(table, in_sample, predicted_all)


def with_predictions(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with the model-error factor and the predicted held-out consistency of every row.

    Each row's factor (:func:`graphcal.estimation.heldout.model_error_factors`) is measured on the rows of
    its training size that neither train on nor judge its held-out group, so no row's prediction has seen
    the placement it predicts; ``predicted`` is ``sqrt(noise^2 + (factor * parameter)^2)`` and
    ``predicted_uncalibrated`` the same with factor 1 (m).
    """
    out = table.copy()
    out["model_error_factor"] = np.nan
    for _, rows in out.groupby("train_size"):
        factors = model_error_factors(rows["consistency"].to_numpy(), rows["predicted_noise"].to_numpy(),
                                      rows["predicted_parameter"].to_numpy(),
                                      [set(t.split("+")) | {h} for t, h in zip(rows["train"], rows["test"],
                                                                               strict=True)],
                                      list(rows["test"]))
        out.loc[rows.index, "model_error_factor"] = factors
    k = out["model_error_factor"].fillna(1.0)
    out["predicted"] = np.hypot(out["predicted_noise"], k * out["predicted_parameter"])
    out["predicted_uncalibrated"] = np.hypot(out["predicted_noise"], out["predicted_parameter"])
    return out


@dataclass(frozen=True)
class ComplianceComparison(Reportable):
    """Geometry against geometry plus compliance (``springs``), each cross-validated on the same folds.

    :meth:`held_out` has one row per held-out placement: its mean held-out consistency (m) under each model
    over the folds that hold it out; :meth:`winner` says which generalises (the lower mean and median over
    every fold, and the placements each wins).
    """

    geometry: CrossValidation
    compliance: CrossValidation
    springs: tuple[str, ...]

    def held_out(self) -> pd.DataFrame:
        g = self.geometry.folds.groupby("test")["consistency"].mean()
        c = self.compliance.folds.groupby("test")["consistency"].mean()
        return pd.DataFrame({"geometry": g, "compliance": c})

    def winner(self) -> tuple[str, str]:
        """(``"geometry"`` or ``"compliance"``, the line saying why)."""
        g, c = self.geometry.folds["consistency"], self.compliance.folds["consistency"]
        per = self.held_out()
        wins = int((per["compliance"] < per["geometry"]).sum())
        better = "compliance" if c.mean() < g.mean() and c.median() < g.median() else "geometry"
        name = f"geometry + compliance ({', '.join(self.springs)})" if better == "compliance" else "geometry alone"
        return better, (f"{name} generalises better: held-out consistency geometry {g.mean() * 1e6:.1f} / "
                        f"{g.median() * 1e6:.1f} um, with compliance {c.mean() * 1e6:.1f} / {c.median() * 1e6:.1f} um "
                        f"(mean/median over {len(g)} folds); compliance lower on {wins} of {len(per)} "
                        "held-out placements")

    def table(self) -> pd.DataFrame:
        return self.held_out()

    def to_json(self) -> dict:
        better, why = self.winner()
        return {"geometry": self.geometry.to_json(), "compliance": self.compliance.to_json(),
                "springs": list(self.springs), "better": better, "why": why}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> ComplianceComparison:
        """The comparison from :meth:`to_json`'s form (``better`` and ``why`` follow from the folds)."""
        return cls(CrossValidation.from_json(data["geometry"]), CrossValidation.from_json(data["compliance"]),
                   tuple(str(s) for s in data["springs"]))

    def report(self) -> str:
        per = self.held_out() * 1e6
        lines = [f"[[Compliance]] geometry against geometry + compliance ({', '.join(self.springs)}), held-out "
                 "consistency by placement (um, mean over the folds that hold it out)",
                 f"    {'placement':>14} {'geometry':>10} {'compliance':>11}"]
        lines += [f"    {str(t):>14} {row['geometry']:>10.1f} {row['compliance']:>11.1f}" for t, row in per.iterrows()]
        lines.append("    " + self.winner()[1])
        return "\n".join(lines) + "\n"


def compare_compliance(dataset: Dataset, springs: tuple[str, ...], train_sizes: tuple[int, ...] = (1,),
                       options: SolveOptions = SolveOptions()) -> ComplianceComparison:
    """:func:`crossval` of the geometry alone (``options`` without compliance) and with the spring constants
    ``springs`` estimated too, on the same folds; the held-out placements judged with each model's joints
    (:func:`calibrated_joints`)."""
    if not springs:
        raise SolveError(f"{param('compliance')}: name the spring constants to compare (spring2,spring3, ...)")
    geometry = crossval(dataset, train_sizes, replace(options, compliance=()))
    compliance = crossval(dataset, train_sizes, replace(options, compliance=tuple(springs)))
    return ComplianceComparison(geometry, compliance, tuple(springs))
