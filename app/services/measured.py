"""Measured data: the fit of the identified parameters, the measured-data loop (answered at once or as a
job's work) and the identification of the supply parameters."""

from __future__ import annotations

from collections.abc import Callable

import bifac3_model as bm
from bifac3_model.identification.static_loop import fit
from bifac3_model.identification.static_loop.fit import FitResult, fit_sequential
from bifac3_model.identification.static_loop.report import LoopReport
from bifac3_model.identification.static_loop.run import run_loop
from bifac3_model.identification.supply_times import (
    ResponseTime,
    SupplyFit,
    fit_supply_to_response_times,
    fit_supply_to_step,
)
from bifac3_model.model.effects import LIBRARY

from ..report import report_dict
from ..schemas import FitIn, LoopIn, SupplyFitIn
from .datasets import loop_inputs, static_dataset

LOOP_BUDGET = {"request": 300_000, "job": 4_000_000}
"""Samples x (candidate effects + 1) one loop may take: a request answered at once (about 17 600 samples
with the whole library), a job (about 235 000 samples). The rounds choose on at most about 2 000 of
them (SELECTION_SAMPLES), the final fits and standard errors use all: a 10 000-sample campaign with two
effects to find took 15.9 s alone and 25.1 s beside a running loop job on 2 cores
(benchmarks/loop_request_busy.py), 60 000 samples 21.0 s (benchmarks/loop_bench_cases.py)."""
FEW_RESPONSE_TIMES = 7
"""Below this many measured response times the supply fit holds b, n and the subsonic index at their
textbook values (FIXED_WITH_FEW) and fits the conductances only."""
FIXED_WITH_FEW = {"critical_pressure_ratio": 0.5, "polytropic_index": 1.4, "subsonic_index": 0.5}


def check_loop_budget(data: bm.Dataset, candidates, where: str) -> None:
    """An InvalidInputError naming `data` when the loop would cost more than its budget (``where``:
    "request" or "job")."""
    m = len(candidates) if candidates else len(LIBRARY)
    cost = data.n * (m + 1)
    if cost > LOOP_BUDGET[where]:
        hint = ("; or run it as a job, POST /api/v1/loops, which may take "
                f"{LOOP_BUDGET['job'] // (m + 1)} samples") if where == "request" else ""
        raise bm.InvalidInputError("data", f"has {data.n} samples for {m} candidate effects: {data.n} x {m + 1} = "
                                   f"{cost} is more than the {LOOP_BUDGET[where]} one loop "
                                   f"{'request ' if where == 'request' else ''}may compute (the cost grows with "
                                   f"both): send at most {LOOP_BUDGET[where] // (m + 1)} samples, or fewer "
                                   f"`candidates`{hint}")


def fit_campaign(data: bm.Dataset, geometry: bm.Geometry, sequential: bool = False) -> FitResult:
    """Bounded nonlinear least squares of (k, c_m, c_e, c_c), or the paper's sequential procedure, on a
    static campaign (the API's and the command line's fit)."""
    return fit_sequential(data, geometry) if sequential else fit(data, geometry)


def static_loop(data: bm.Dataset, geometry: bm.Geometry, where: str, **options) -> LoopReport:
    """The measured-data loop on a static campaign within the budget of ``where`` ("request" or "job"),
    ``options`` those of :func:`bifac3_model.run_loop` (the API's loop, at once or as a job, and the
    command line's)."""
    check_loop_budget(data, options.get("candidates"), where)
    return run_loop(data, geometry, **options)


def fit_data(store, body: FitIn) -> FitResult:
    """:func:`fit_campaign` on the campaign of ``body``."""
    return fit_campaign(static_dataset(store, body), body.geometry.build(), body.method == "sequential")


def loop(store, body: LoopIn) -> LoopReport:
    """The measured-data loop on the campaign of ``body``, within a request's budget."""
    data, heldout, g = loop_inputs(store, body)
    return static_loop(data, g, "request", heldout=heldout, candidates=body.candidates, alpha=body.alpha)


def loop_work(store, body: LoopIn) -> Callable[[Callable], dict]:
    """The inputs read and checked now, within a job's budget; the loop itself as a job's work,
    ``work(progress) -> report dict``."""
    data, heldout, geometry = loop_inputs(store, body)
    check_loop_budget(data, body.candidates, "job")

    def work(progress) -> dict:  # the budget was checked above, when the job was submitted
        rep = run_loop(data, geometry, heldout=heldout, candidates=body.candidates, alpha=body.alpha,
                       progress=progress)
        return report_dict(rep)

    return work


def supply_fit(body: SupplyFitIn) -> SupplyFit:
    """The supply parameters from measured response times (t99), or from a measured isometric step
    response; an input error names the request's fields."""
    g, k, s = body.parts()
    if body.response_times is not None:
        tests = [ResponseTime(r.mode, r.supply_pressure, r.L, r.t99) for r in body.response_times]
        try:
            return fit_supply_to_response_times(g, k, tests,
                                                fixed=dict(FIXED_WITH_FEW) if len(tests) < FEW_RESPONSE_TIMES else None)
        except bm.InvalidInputError as exc:  # the library's names for the API's fields
            if exc.argument in ("tests", "L"):
                raise bm.InvalidInputError("response_times" if exc.argument == "tests" else "response_times.L",
                                           exc.reason.replace("tests", "response times")) from None
            raise
    st = body.step
    return fit_supply_to_step(g, k, mode=st.mode, supply_pressure=st.supply_pressure, L=st.L, t=st.t, p_c=st.p_c,
                              p_i=st.p_i, p_e=st.p_e, initial=s)
