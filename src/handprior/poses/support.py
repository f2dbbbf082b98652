"""Distance of a start pose to the training initial-state distribution, and a logistic model of success on it.

Both distances live in the 14 arm joints (radians); the hands are left out (open hands sit on their joint limits
and carry no variance worth normalising by).

* **Mahalanobis** d_M(q) = sqrt((x − μ)ᵀ Σ⁻¹ (x − μ)), x the arm joints of q, μ and Σ the mean and covariance of
  the training initial states, Σ shrunk towards (tr S / p)·I by the Ledoit–Wolf coefficient (first frames of a
  few hundred jittered demonstrations around a few poses give a near-singular sample covariance). Unitless: "how
  many standard deviations of the training spread away".
* **kNN** d_k(q): the mean Euclidean distance, radians, from x to its k nearest training states (k = 5).

The risk model is a logistic regression of per-episode success on one of the distances, P(success | d) =
σ(a + b·d), fitted by Newton–IRLS with a small ridge on b (a perfectly separated sample then still gives a
finite, steep fit). ``risk`` = 1 − P(success). Beside it: Spearman's rank correlation of per-pose success (and of
|H_prior|) with distance, and, on held-out poses, the fit's Brier score against the held-out base rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handprior.errors import InputError
from handprior.embodiment import ARM_INDICES
from handprior.vocabulary import OK

RISK_SCHEMA = "handprior.risk/1"
DISTANCES = ("mahalanobis", "knn")
DEFAULT_K = 5
RIDGE = 1e-3
"""Ridge on the standardized slope of the logistic fit (keeps a separated sample finite)."""


@dataclass(frozen=True)
class TrainingSupport:
    """The training initial states in the arm joints, their mean and shrunk covariance.

    Attributes:
        states: (N, 14) arm joints of the training first frames, radians.
        mean: (14,) radians.
        covariance: (14, 14) Ledoit–Wolf shrunk covariance, rad².
        shrinkage: the coefficient α ∈ [0, 1] towards the scaled identity.
        k: neighbours of the kNN distance.
    """

    states: np.ndarray
    mean: np.ndarray
    covariance: np.ndarray
    shrinkage: float
    k: int = DEFAULT_K

    @classmethod
    def fit(cls, initial_states: np.ndarray, k: int = DEFAULT_K) -> TrainingSupport:
        """From (N, 28) first frames, N ≥ 2."""
        states = np.asarray(initial_states, dtype=float)
        if states.ndim != 2 or states.shape[1] != 28 or len(states) < 2:
            raise InputError(f"the training support needs at least 2 initial states of 28 joints, got {states.shape}")
        x = states[:, ARM_INDICES]
        covariance, shrinkage = ledoit_wolf(x)
        eigenvalues = np.linalg.eigvalsh(covariance)
        if eigenvalues[0] <= 1e-12 * eigenvalues[-1]:
            raise InputError(f"the {len(x)} training first frames span too few directions of the arm joints for a "
                             "Mahalanobis distance (singular covariance, no shrinkage estimated): give a dataset "
                             "with more episodes")
        return cls(states=x, mean=x.mean(axis=0), covariance=covariance, shrinkage=shrinkage, k=min(k, len(x)))

    def mahalanobis(self, q: np.ndarray) -> np.ndarray:
        """d_M of (..., 28) poses."""
        diff = np.asarray(q, dtype=float)[..., ARM_INDICES] - self.mean
        solved = np.linalg.solve(self.covariance, diff.reshape(-1, len(self.mean)).T).T.reshape(diff.shape)
        return np.sqrt(np.einsum("...i,...i->...", diff, solved))

    def knn(self, q: np.ndarray) -> np.ndarray:
        """d_k of (..., 28) poses, radians."""
        x = np.asarray(q, dtype=float)[..., ARM_INDICES]
        distances = np.linalg.norm(x[..., None, :] - self.states, axis=-1)
        return np.sort(distances, axis=-1)[..., : self.k].mean(axis=-1)

    def distance(self, q: np.ndarray, kind: str) -> np.ndarray:
        if kind not in DISTANCES:
            raise InputError(f"unknown distance {kind!r}: use one of {', '.join(DISTANCES)}")
        return self.mahalanobis(q) if kind == "mahalanobis" else self.knn(q)

    def as_json(self) -> dict:
        return {"n_states": len(self.states), "space": "14 arm joints", "mean": self.mean.tolist(),
                "shrinkage": self.shrinkage, "k": self.k}


def ledoit_wolf(x: np.ndarray) -> tuple[np.ndarray, float]:
    """Ledoit & Wolf (2004): the covariance of ``x`` (N, p) shrunk towards μ·I, μ = tr(S)/p; returns (Σ, α)."""
    centred = x - x.mean(axis=0)
    n, p = centred.shape
    sample = centred.T @ centred / n
    mu = np.trace(sample) / p
    target = mu * np.eye(p)
    d2 = float(np.sum((sample - target) ** 2))
    outer = np.einsum("ni,nj->nij", centred, centred)
    b2 = min(float(np.sum((outer - sample) ** 2)) / n**2, d2)
    alpha = b2 / d2 if d2 > 0 else 1.0
    covariance = (1 - alpha) * sample + alpha * target
    if mu <= 0:
        raise InputError("the training initial states are all identical in the arm joints: no spread to measure")
    return covariance, float(alpha)


@dataclass(frozen=True)
class RiskFit:
    """P(success | d) = σ(intercept + slope·d) on one distance, from ``n`` episodes at ``n_poses`` start poses."""

    distance: str
    intercept: float
    slope: float | None
    n: int
    n_success: int
    n_poses: int

    def success_probability(self, d: np.ndarray) -> np.ndarray:
        return _sigmoid(self.intercept + (self.slope or 0.0) * np.asarray(d, dtype=float))

    def risk(self, d: np.ndarray) -> np.ndarray:
        """1 − P(success | d)."""
        return 1.0 - self.success_probability(d)

    def as_json(self) -> dict:
        return {"distance": self.distance, "model": "P(success) = 1 / (1 + exp(-(intercept + slope * d)))",
                "intercept": self.intercept, "slope": self.slope, "n_episodes": self.n,
                "n_success": self.n_success, "n_poses": self.n_poses}


def fit_risk(distance: np.ndarray, success: np.ndarray, kind: str, n_poses: int) -> RiskFit:
    """Logistic regression of ``success`` (0/1 per episode) on ``distance`` by Newton–IRLS.

    Without both outcomes, or without spread in ``distance``, only the intercept (the observed rate, clipped to
    (0, 1) by half an episode) is fitted and ``slope`` is ``None``.
    """
    d = np.asarray(distance, dtype=float)
    y = np.asarray(success, dtype=float)
    if len(d) == 0 or len(d) != len(y):
        raise ValueError(f"a risk fit needs one distance per episode (got {len(d)} distances, {len(y)} outcomes)")
    k, n = int(y.sum()), len(y)
    if k in (0, n) or np.ptp(d) == 0:
        rate = (k + 0.5) / (n + 1.0)
        return RiskFit(kind, float(math.log(rate / (1 - rate))), None, n, k, n_poses)
    centre, scale = d.mean(), d.std()
    z = np.column_stack([np.ones(n), (d - centre) / scale])
    beta = np.zeros(2)
    penalty = np.diag([0.0, RIDGE * n])
    for _ in range(100):
        p = _sigmoid(z @ beta)
        gradient = z.T @ (y - p) - penalty @ beta
        hessian = (z * (p * (1 - p))[:, None]).T @ z + penalty
        step = np.linalg.solve(hessian, gradient)
        beta += step
        if np.max(np.abs(step)) < 1e-10:
            break
    slope = beta[1] / scale
    return RiskFit(kind, float(beta[0] - slope * centre), float(slope), n, k, n_poses)


def rank_correlation(x: np.ndarray, y: np.ndarray) -> dict:
    """Spearman's ρ and its two-sided p (scipy), over the finite pairs; ``None`` values with fewer than 3."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(y[keep]) == 0:
        return {"rho": None, "p": None, "n": int(keep.sum())}
    result = spearmanr(x[keep], y[keep])
    return {"rho": float(result.statistic), "p": float(result.pvalue), "n": int(keep.sum())}


def held_out_check(fit: RiskFit, distance: np.ndarray, success: np.ndarray) -> dict:
    """The fit's Brier score on held-out episodes against predicting their own base rate (skill > 0: the distance
    carries information beyond the rate; the base rate uses the held-out outcomes, so this favours it)."""
    d, y = np.asarray(distance, dtype=float), np.asarray(success, dtype=float)
    if len(y) == 0:
        return {"n_episodes": 0, "brier": None, "brier_base_rate": None, "skill": None}
    brier = float(np.mean((fit.success_probability(d) - y) ** 2))
    base = float(np.mean((y.mean() - y) ** 2))
    return {"n_episodes": int(len(y)), "n_success": int(y.sum()), "brier": brier, "brier_base_rate": base,
            "skill": None if base == 0 else 1.0 - brier / base}


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -500, 500)))


@dataclass(frozen=True)
class StartOutcomes:
    """Scored full-observation episodes of rollout stores: which policy started where, and whether it succeeded.

    Attributes:
        policy: (E,) policy names.
        start: (E,) the start pose's name: the pose, or a pose intervention's name (its own start pose).
        values: (E, 28) the start poses, radians.
        success: (E,) 1.0 / 0.0.
    """

    policy: np.ndarray
    start: np.ndarray
    values: np.ndarray
    success: np.ndarray

    @classmethod
    def from_episodes(cls, table: dict, policies: list[str] | None = None) -> StartOutcomes:
        """From a rollout store's episodes table (``to_pydict()``): ok, full-observation episodes with a success
        label, of ``policies`` (default: all)."""
        keep = [i for i, status in enumerate(table["status"])
                if status == OK and table["full_observation"][i] and table["success"][i] is not None
                and (policies is None or table["policy"][i] in policies)]
        start = [table["pose"][i] if table["condition"][i] == "none" else table["condition"][i] for i in keep]
        return cls(policy=np.array([table["policy"][i] for i in keep], dtype=object),
                   start=np.array(start, dtype=object),
                   values=np.array([table["pose_values"][i] for i in keep], dtype=float).reshape(len(keep), 28),
                   success=np.array([float(table["success"][i]) for i in keep]))

    @staticmethod
    def concatenate(parts: list[StartOutcomes]) -> StartOutcomes:
        return StartOutcomes(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                               ("policy", "start", "values", "success")))

    def __len__(self) -> int:
        return len(self.success)


def support_points(support: TrainingSupport, outcomes: StartOutcomes, h_priors: dict[tuple[str, str], float]) -> list[dict]:
    """Per (policy, start pose): both distances, successes k of n, and |H_prior| (from ``h_priors``, if known)."""
    points = []
    keys = sorted(set(zip(outcomes.policy, outcomes.start)))
    for policy, start in keys:
        rows = (outcomes.policy == policy) & (outcomes.start == start)
        values = outcomes.values[np.flatnonzero(rows)[0]]
        h = h_priors.get((policy, start))
        points.append({"policy": policy, "pose": start, "mahalanobis": float(support.mahalanobis(values)),
                       "knn": float(support.knn(values)), "k": int(outcomes.success[rows].sum()),
                       "n": int(rows.sum()), "success_rate": float(outcomes.success[rows].mean()),
                       "abs_h_prior": None if h is None or not math.isfinite(h) else abs(h)})
    return points


def risk_document(support: TrainingSupport, outcomes: StartOutcomes, h_priors: dict[tuple[str, str], float],
                  kind: str, predict: dict[str, np.ndarray], held_out: StartOutcomes | None = None) -> dict:
    """Everything ``handprior poses risk`` reports (schema ``handprior.risk/1``)."""
    if not len(outcomes):
        raise InputError("no scored full-observation episodes to fit the risk on")
    points = support_points(support, outcomes, h_priors)
    fit = fit_risk(support.distance(outcomes.values, kind), outcomes.success, kind, len(points))
    by_point = {key: np.array([p[key] if p[key] is not None else np.nan for p in points], dtype=float)
                for key in ("mahalanobis", "knn", "success_rate", "abs_h_prior")}
    doc = {
        "schema": RISK_SCHEMA, "support": support.as_json(), "fit": fit.as_json(), "points": points,
        "rank_correlation": {f"{y}_vs_{x}": rank_correlation(by_point[x], by_point[y])
                             for x in DISTANCES for y in ("success_rate", "abs_h_prior")},
        "predictions": [{"pose": name, "mahalanobis": float(support.mahalanobis(q)), "knn": float(support.knn(q)),
                         "risk": float(fit.risk(support.distance(q, kind)))} for name, q in predict.items()],
    }
    if held_out is not None:
        held = support_points(support, held_out, {})
        doc["held_out"] = {**held_out_check(fit, support.distance(held_out.values, kind), held_out.success),
                           "points": held,
                           "rank_correlation": rank_correlation([p[kind] for p in held],
                                                                [p["success_rate"] for p in held])}
    return doc

