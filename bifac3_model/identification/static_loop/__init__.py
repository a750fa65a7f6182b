"""The measured-data loop: fit, residual diagnostics, trace to a missing effect, add it, report.

1. :func:`fit` - bounded nonlinear least squares (``scipy.optimize.least_squares``, trust-region
   reflective, ``x_scale``) of the identified parameters (k, c_m, c_e, c_c) and of any effects,
   with standard errors from the Jacobian at the solution, the parameter correlation, and
   warnings where a parameter is not identifiable. :func:`fit_sequential` is the paper's own
   procedure (section 6).
2. :func:`residual_diagnostics` - the residual against L, each pressure, the fitted force, sample
   order, mode and direction, with a one-way analysis of variance per variable (binned for the
   continuous ones) and a runs test in sample order; Bonferroni-corrected.
3. :func:`score_candidates` - each named effect scored by a Lagrange-multiplier (score) test on
   the linearised fit (LM = r' P r / sigma^2 ~ chi^2(q), P the projection on the candidate's
   Jacobian columns orthogonalised against the current parameters), Holm-corrected for testing
   many candidates, and by grouped cross-validation (whole sweeps held out). A candidate whose
   Jacobian lies (almost) in the span of the current parameters cannot be told apart from them.
4. :func:`run_loop` - add the best justified effect, refit everything jointly, repeat while
   held-out error improves. A named effect is claimed only if it achieves most of what a generic
   data-driven correction achieves; otherwise that generic correction, clearly labelled, is used
   and the report says that no physical explanation was found.

The rounds run on the loop skeleton (:mod:`bifac3_model.identification.skeleton`), to which
:class:`~.run.StaticLoop` supplies these pieces.

Modules: :mod:`.fit`, :mod:`.outliers`, :mod:`.diagnostics`, :mod:`.selection`, :mod:`.equivalence`,
:mod:`.report`, :mod:`.run`.
"""

from .diagnostics import Diagnostics, Metrics, metrics, residual_diagnostics
from .fit import (
    BASE,
    FitResult,
    Template,
    fit,
    fit_sequential,
    global_fit,
    noise_model,
    prediction_band,
    with_jackknife_errors,
)
from .report import LoopReport, StepRecord
from .run import run_loop, split_heldout
from .selection import CandidateScore, cv_rmse, score_candidates

__all__ = ["BASE", "CandidateScore", "Diagnostics", "FitResult", "LoopReport", "Metrics", "StepRecord", "Template",
           "cv_rmse", "fit", "fit_sequential", "global_fit", "metrics", "noise_model", "prediction_band",
           "residual_diagnostics", "run_loop", "score_candidates", "split_heldout", "with_jackknife_errors"]
