"""What the supply loop found: its report, the runs measured and modelled, the data-driven
correction (its regressors and its fit) and the conclusion in words."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .fit import SupplyRunsFit


@dataclass(frozen=True)
class Correction:
    """A data-driven correction of the chamber pressures: no physical claim, a regression of what
    the named effects leave on the training runs, per chamber, on the model's own signals.

    terms : the regressors, described.  coefficients : (3, len(terms)) per chamber (c, i, e).
    heldout_before, heldout_after : held-out RMS pressure error without and with it [Pa].
    """

    terms: tuple[str, ...]
    coefficients: np.ndarray
    heldout_before: float
    heldout_after: float
    label: str = ("data-driven correction: a regression of the residual on the model's pressure, its square, "
                  "its rate and the port's pressure drop; no physical meaning")

    def apply(self, p_model: np.ndarray, p_supply: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Corrected pressures (3, N) of one run from its model pressures and supply (3, N) [Pa]."""
        return p_model + np.einsum("knj,kj->kn", _features(p_model, p_supply, t), self.coefficients)


CORRECTION_TERMS = ("1 [Pa]", "p [Pa]", "p^2 / 100 kPa [Pa]", "dp/dt x 1 ms [Pa]", "(p_s - p) [Pa]")


def _features(p: np.ndarray, ps: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Regressors (3, N, 5) of CORRECTION_TERMS for one run's model pressures p and supply ps (3, N)."""
    rate = np.gradient(p, t, axis=1) * 1e-3
    return np.stack([np.ones_like(p), p, p ** 2 / 1e5, rate, ps - p], axis=-1)


def fit_correction(p_train, p_held, pb_train, pb_held) -> tuple[Correction, float]:
    """The data-driven correction fitted on the training runs' residuals (model pressures ``p_train``
    (R, 3, N) of the problem ``pb_train``), and its RMSE [Pa] on the held-out ones."""
    def design(pb, p):
        X = np.stack([_features(p[j], pb.ps[j], pb.t[j]) for j in range(pb.R)])  # (R, 3, N, 5)
        return X, (pb.measured - p), pb.mask[:, 0, :].astype(bool)

    X, y, m = design(pb_train, p_train)
    coef = np.empty((3, len(CORRECTION_TERMS)))
    for k in range(3):
        A, b = X[:, k][m], y[:, k][m]
        scale = np.maximum(np.sqrt(np.mean(A ** 2, axis=0)), 1e-12)
        coef[k] = np.linalg.lstsq(A / scale, b, rcond=None)[0] / scale
    Xh, yh, mh = design(pb_held, p_held)
    corrected = np.einsum("rknj,kj->rkn", Xh, coef)
    before = float(np.sqrt(np.sum((yh * pb_held.mask) ** 2) / pb_held.n_residuals))
    after = float(np.sqrt(np.sum(((yh - corrected) * pb_held.mask) ** 2) / pb_held.n_residuals))
    return Correction(CORRECTION_TERMS, coef, before, after), after


@dataclass(frozen=True)
class RunPrediction:
    """One run, measured and modelled: t [s], pressures (3, N) [Pa], forces [N]."""

    run: int
    heldout: bool
    t: np.ndarray
    measured: np.ndarray
    baseline: np.ndarray
    final: np.ndarray
    F_measured: np.ndarray
    F_baseline: np.ndarray
    F_final: np.ndarray

    def rmse(self, model: str) -> float:
        """RMS chamber-pressure error [Pa] of the ``model`` ('baseline' or 'final') on this run."""
        return float(np.sqrt(np.mean((getattr(self, model) - self.measured) ** 2)))


def force_rmse(data, runs, F) -> float:
    """RMS force error [N] of the model forces ``F`` (R, N) on ``runs`` of ``data``."""
    err = [F[j, :data.run(r).n] - data.run(r).F for j, r in enumerate(runs)]
    return float(np.sqrt(np.mean(np.concatenate(err) ** 2)))


@dataclass(frozen=True)
class SupplyLoopReport:
    """Result of :func:`~bifac3_model.identification.supply_loop.run.run_supply_loop`.

    baseline, final : the fits before and after the effects were added.
    heldout_before, heldout_after : RMS chamber-pressure error on the held-out runs [Pa] (after:
    with the correction, if one was added).  force_before, force_after : RMS force error on them [N].
    noise : the pressure readings' noise [Pa].  noise_floor : the held-out error the true model
    would make [Pa] (:func:`~bifac3_model.identification.supply_loop.run.noise_floor`).  effects :
    names added, in order.  evidence : name -> dict
    (likelihood-ratio statistic, p-value, held-out RMSE with it [Pa], equivalent explanations).
    rejected : name -> reason.  correction : the data-driven correction, or None.
    equivalents : name added -> the effects that explain the data as well.  rounds : per round, the
    likelihood-ratio screen (statistic, p) of every candidate.  conclusion : text.  train_runs, heldout_runs : the
    split (by run).  predictions : every run, measured and modelled.  held_parameters : the supply
    parameters the baseline did not identify, each with why (no training run excites it).

    Every run, training or held out, is replayed from the chamber pressures recorded before its
    supply moves (:func:`~bifac3_model.identification.supply_loop.fit.initial_pressures`), with the
    batch replay at EXACT_SUBSTEPS: ``POST /api/v1/identified/replay`` gives the same error on a run
    given those pressures as its ``initial_pressures`` (REPLAY_NOTE).
    """

    baseline: SupplyRunsFit
    final: SupplyRunsFit
    heldout_before: float
    heldout_after: float
    force_before: float
    force_after: float
    noise: float
    noise_floor: float
    effects: tuple[str, ...]
    evidence: dict
    rejected: dict
    correction: Correction | None
    equivalents: dict
    rounds: tuple
    conclusion: str
    train_runs: tuple[int, ...]
    heldout_runs: tuple[int, ...]
    predictions: tuple[RunPrediction, ...]
    held_parameters: dict = field(default_factory=dict)

    def stderr(self) -> dict[str, float]:
        return dict(zip(self.final.names, self.final.stderr, strict=True))


REPLAY_NOTE = ("each run replayed from the chamber pressures recorded before its supply moves (the mean of its "
               "first samples, at most 20), driven by its recorded supply pressures and plate distance; "
               "/identified/replay gives the same error on a run given those pressures as initial_pressures")
"""How the report's errors are computed, in its words."""

EXPLAINED_BY_NOISE = 1.3
"""A held-out error within this factor of the noise floor is what the noise explains: no correction
is tried, and the conclusion says no structure is left."""


def conclusion(added, equivalents, correction: Correction | None, before: float, after: float, floor: float,
               noise: float, held_parameters=None, unclaimed=()) -> str:
    """The report's conclusion: the effects ``added`` (with their ``equivalents``), the correction,
    the held-out error ``before`` and ``after`` against the noise ``floor`` [Pa], the parameters
    held, the named effects ``unclaimed`` (they lowered the error but left it far above the floor)."""
    parts = []
    if unclaimed:
        parts.append(f"{', '.join(unclaimed)} lowered the held-out error but left it far above the noise floor: "
                     "the records hold an effect outside the library, so no named effect is claimed.")
    if added:
        parts.append(f"Added {', '.join(added)}.")
        for n in added:
            if equivalents[n]:
                parts.append(f"The data cannot tell {n} from {', '.join(equivalents[n])}: they explain it equally "
                             "well; measure differently (other supply pressures, an exhaust phase) to decide.")
    else:
        parts.append("No named supply effect is needed." if correction is None and after <= EXPLAINED_BY_NOISE * floor
                     else "No named supply effect explains the residual.")
    if correction is not None:
        parts.append("A data-driven correction (no physical meaning) was added for what no named effect explains.")
    parts.append(f"Held-out RMS pressure error {before:.0f} -> {after:.0f} Pa (noise floor {floor:.0f} Pa: "
                 f"{noise:.0f} Pa of pressure noise and the supply readings' noise)"
                 + ("." if after <= EXPLAINED_BY_NOISE * floor else "; structure is left in the residual."))
    if held_parameters:
        parts.append("Not identified: " + "; ".join(f"{n} ({why})" for n, why in held_parameters.items()) + ".")
    return " ".join(parts)
