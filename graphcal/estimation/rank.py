"""The rank check of a solve: which directions of the whitened Jacobian the data do not see.

Numpy only (a QR and an SVD), so that every solve can run it without loading the
full identifiability analysis (:mod:`graphcal.estimation.identifiability`,
which needs SciPy's pivoted QR).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Null-space components above this (relative) magnitude name a parameter in a tied group.
GROUP_THRESHOLD = 1e-3


@dataclass(frozen=True)
class RankAnalysis:
    """Rank, conditioning and null space of a column-scaled Jacobian.

    singular_values are those of the column-scaled matrix, descending;
    ``condition_number`` is their ratio (inf when rank-deficient);
    ``zero_columns`` are parameters that do not affect any residual;
    ``groups`` are sets of parameters tied by the null space, each with
    the null direction ``directions[i]`` (dict name -> coefficient, in
    column-scaled units, largest entry 1).
    """

    names: tuple[str, ...]
    singular_values: np.ndarray
    rank: int
    tolerance: float
    condition_number: float
    zero_columns: tuple[str, ...]
    groups: tuple[tuple[str, ...], ...]
    directions: tuple[dict[str, float], ...]

    @property
    def n_params(self) -> int:
        return len(self.names)

    @property
    def full_rank(self) -> bool:
        return self.rank == self.n_params

    @property
    def non_identifiable(self) -> tuple[str, ...]:
        """Every parameter in a zero column or a null-space group, in column order."""
        tied = set(self.zero_columns).union(*self.groups) if self.groups else set(self.zero_columns)
        return tuple(n for n in self.names if n in tied)

    def describe(self) -> str:
        """One line: ``alpha6 (zero column); d1 ~ fixture0_z; ...``."""
        parts = [f"{n} (zero column)" for n in self.zero_columns]
        for direction in self.directions:
            items = sorted(direction.items(), key=lambda kv: -abs(kv[1]))
            head, rest = items[0][0], [n for n, _ in items[1:]]
            parts.append(f"{head} ~ {', '.join(rest)}" if rest else f"{head} (unobservable)")
        return "; ".join(parts)


def analyse_rank(jacobian: np.ndarray, names: tuple[str, ...] | list[str], tolerance: float = 1e-8) -> RankAnalysis:
    """Numerical rank and null-space groups of a Jacobian (rows x len(names))."""
    names = tuple(names)
    jac = np.asarray(jacobian, dtype=float)
    norms = np.linalg.norm(jac, axis=0)
    top = norms.max() if norms.size else 0.0
    zero = norms <= 1e-12 * max(top, 1e-300)
    keep = np.flatnonzero(~zero)
    if keep.size:
        # the SVD of R (P x P) of a QR of the scaled Jacobian: the same singular values and right vectors,
        # without the N x P left vectors or a scaled copy (each 54 MB at 200,000 poses)
        _, s, vt = np.linalg.svd(_scaled_r(jac, keep, norms[keep]), full_matrices=False)
    else:
        s, vt = np.zeros(0), np.zeros((0, 0))
    rank = int(np.sum(s > tolerance * s[0])) if s.size else 0
    kept_names = [names[i] for i in keep]
    groups, directions = _null_groups(vt[rank:], kept_names)
    cond = float(s[0] / s[-1]) if s.size and rank == keep.size and rank == len(names) else float("inf")
    return RankAnalysis(
        names=names,
        singular_values=s,
        rank=rank,
        tolerance=tolerance,
        condition_number=cond,
        zero_columns=tuple(names[i] for i in np.flatnonzero(zero)),
        groups=groups,
        directions=directions,
    )


#: rows of the Jacobian scaled and factored at a time by :func:`_scaled_r`
QR_CHUNK = 16384


def _scaled_r(jac: np.ndarray, keep: np.ndarray, norms: np.ndarray) -> np.ndarray:
    """R of a QR of ``jac[:, keep] / norms``, factored chunk by chunk (R of the stacked chunks' Rs)."""
    parts = [np.linalg.qr(jac[i : i + QR_CHUNK, keep] / norms, mode="r") for i in range(0, jac.shape[0], QR_CHUNK)]
    return parts[0] if len(parts) == 1 else np.linalg.qr(np.vstack(parts), mode="r")


def _null_groups(null_rows: np.ndarray,
                 names: list[str]) -> tuple[tuple[tuple[str, ...], ...], tuple[dict[str, float], ...]]:
    """Connected groups of parameters tied by the null space, and one direction per group."""
    if null_rows.size == 0:
        return (), ()
    proj = null_rows.T @ null_rows  # projector onto the null space, in parameter coordinates
    involved = np.flatnonzero(np.diag(proj) > GROUP_THRESHOLD)
    # connected components of "share a null direction"
    parent = {i: i for i in involved}

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a in involved:
        for b in involved:
            if a < b and abs(proj[a, b]) > GROUP_THRESHOLD:
                parent[find(a)] = find(b)
    comps: dict[int, list[int]] = {}
    for i in involved:
        comps.setdefault(find(i), []).append(int(i))
    groups, directions = [], []
    for members in sorted(comps.values(), key=lambda m: m[0]):
        sub = proj[np.ix_(members, members)]
        w, v = np.linalg.eigh(sub)
        vec = v[:, -1]
        vec = vec / vec[np.argmax(np.abs(vec))]
        groups.append(tuple(names[i] for i in members))
        directions.append({names[i]: float(c) for i, c in zip(members, vec, strict=True) if abs(c) > 1e-6})
    return tuple(groups), tuple(directions)

