"""The supply loop on recorded transients: its inputs read and checked before any work starts, its work
(answered at once or run as a job)."""

from __future__ import annotations

from collections.abc import Callable

from bifac3_model.identification.supply_loop.run import run_supply_loop, split_runs
from bifac3_model.presets import PROTOTYPE

from ..report import supply_report_dict
from ..schemas import SupplyLoopIn
from .datasets import transient_dataset


def supply_loop(data, geometry, supply, identified, **options):
    """The supply loop on recorded transients (``options`` those of
    :func:`~bifac3_model.identification.supply_loop.run.run_supply_loop`, which checks its held-out
    split before any fit): the API's loop and the command line's."""
    return run_supply_loop(data, geometry, supply, identified, **options)


def supply_loop_work(store, body: SupplyLoopIn) -> Callable[..., dict]:
    """Everything the loop needs, checked now (an unusable split, run or geometry is refused before any
    work); the loop itself, ``work(progress=None) -> report dict``."""
    data = transient_dataset(store, body)
    g = body.geometry.build()
    split_runs(data, body.heldout_runs, g)
    identified = body.identified.build() if body.identified else PROTOTYPE.identified
    supply = body.supply.build() if body.supply else None  # the loop's start: read off the records when absent

    def work(progress=None) -> dict:
        rep = supply_loop(data, g, supply, identified, heldout_runs=body.heldout_runs, candidates=body.candidates,
                          alpha=body.alpha, progress=progress)
        return supply_report_dict(rep)

    return work
