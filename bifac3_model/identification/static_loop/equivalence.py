"""Other sets of effects that explain the data as well as the loop's own (equivalent explanations),
and the measurement that would tell them apart.

The loop adds effects one at a time, so when two sets of effects predict the same readings it names
whichever came first. The commonest case is the bench's own gains: eq. (21) is nearly proportional
to the three pressures together, so a gain error of every pressure transducer at once is a gain of
the load cell, and a gain on one transducer is, within the noise, opposite gains on the other two
and a load-cell gain. Recalibrating the instruments the report names would then be the wrong repair.

Alternatives tried (:func:`alternatives`): each named effect replaced by another candidate that was
significant against the baseline and, in the round that added the named one, scored at least a
quarter of its score statistic (the loop's RIVAL_SCORE: an effect that explains the same residual
projects it alike), and the pressure transducers' errors traded for those of one or
both other transducers with a load-cell gain. Each is fitted to the training data (to every k-th sample,
about CV_SAMPLES, of a large campaign); it is equivalent when
its held-out error is not larger than the loop's by more than two standard errors of the difference
(the paired squared errors, averaged per sweep, as the sweeps are the independent units) nor by more
than the 5 % the loop asks of a justified term.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from ...model.effects import DATA_DRIVEN, LIBRARY, Effect
from ...model.geometry import Geometry
from ..dataset import Dataset
from .fit import BASE, SEARCH_TOL, FitResult, Template, _predict, fit
from .selection import CV_SAMPLES

PRESSURE_SENSORS = ("pressure_sensor_c", "pressure_sensor_i", "pressure_sensor_e")


def alternatives(names, candidates, rivals=None) -> list[tuple[str, ...]]:
    """Sets of effects to compare with ``names`` (see the module notes), each once. ``rivals`` - for a
    name, the only candidates tried in its place (those that scored near it when it was added)."""
    names, candidates, rivals = list(names), list(candidates), rivals or {}
    out = []
    for i in range(len(names)):
        out += [tuple(names[:i] + [c] + names[i + 1:]) for c in candidates
                if c not in names and LIBRARY[c].extends != names[i]  # a superset explains what it contains
                and (names[i] not in rivals or c in rivals[names[i]])]
    sensors = [n for n in names if n in PRESSURE_SENSORS]
    other = [n for n in PRESSURE_SENSORS if n not in sensors and n in candidates]
    if sensors and other:  # the named transducers' errors for those of the others, one or all, with the load cell's
        rest = [n for n in names if n not in PRESSURE_SENSORS]
        gain = [] if "load_cell_gain" in rest else ["load_cell_gain"]
        for k in range(1, len(other) + 1):
            out += [tuple(rest + list(trade) + gain) for trade in combinations(other, k)]
    seen, unique = {frozenset(names)}, []
    for alt in out:
        if frozenset(alt) not in seen:
            seen.add(frozenset(alt))
            unique.append(alt)
    return unique


@dataclass(frozen=True)
class Equivalent:
    """A set of effects that explains the data as well as the loop's.

    effects : fitted (SI).  fit : the training fit.  heldout_rmse, train_rmse [N] : its errors
    (held-out: on the samples not flagged as outliers).  tell_apart : the measurements that would
    separate it from the loop's set.  differs : the effects in one set and not the other.
    """

    effects: tuple[Effect, ...]
    fit: FitResult
    heldout_rmse: float
    train_rmse: float
    differs: tuple[str, ...]
    tell_apart: str


def tell_apart(names_a, names_b) -> tuple[tuple[str, ...], str]:
    """The effects in one set and not the other, and the measurements that separate them."""
    differs = tuple(n for n in list(names_a) + list(names_b) if (n in names_a) != (n in names_b))
    how = list(dict.fromkeys(LIBRARY[n].separated_by for n in differs if LIBRARY[n].separated_by))
    return differs, "; ".join(how)


def equivalent_explanations(final: FitResult, train: Dataset, heldout: Dataset, geometry: Geometry,
                            candidates, inliers: np.ndarray, noise, *, z: float = 2.0,
                            tolerance: float = 0.05, rivals=None) -> list[Equivalent]:
    """The alternatives to ``final``'s named effects that predict the held-out ``inliers`` as well
    (see the module notes): not worse by more than ``z`` standard errors of the paired difference,
    and within ``tolerance`` of its held-out RMSE (the loop's own margin for a justified term).
    The fewest effects first, then the best. None when ``final`` has no named effect. When it has a
    data-driven correction, the alternatives are to its named effects and have none: a set of named
    effects that predicts as well as the loop's named ones with a correction is a physical
    explanation the greedy search missed."""
    names = [e.name for e in final.effects if e.name != DATA_DRIVEN]
    if not names:
        return []
    h = heldout.subset(inliers)
    direction = h.direction()
    e_final = _predict(final.template, final.values, h, geometry, direction, final.noise) - h.F
    groups = np.unique(h.sweeps(), return_inverse=True)[1].reshape(-1)
    counts = np.bincount(groups)
    start = {n: final.value(n) for n in BASE}
    train = train.thinned(CV_SAMPLES)  # alternatives are compared, not reported to the last digit
    found = []
    for alt in alternatives(names, candidates, rivals):
        template = Template(tuple((n, ()) for n in alt))
        # the effects it shares with the loop's set start where the loop's fit has them
        shared = {n: v for n, v in zip(final.names, final.values, strict=True) if n.split(".", 1)[0] in alt}
        f = fit(train, geometry, template, initial=start | shared, noise=noise, tol=SEARCH_TOL, max_nfev=100)
        if f.beyond_edges(train, geometry):
            continue  # it needs an implausible value: no explanation
        e_alt = _predict(template, f.values, h, geometry, direction, f.noise) - h.F
        per_sweep = np.bincount(groups, e_alt**2 - e_final**2) / counts
        g = per_sweep.size
        margin = z * float(np.std(per_sweep, ddof=1)) / np.sqrt(g) if g > 1 else 0.0
        rmse = float(np.sqrt(np.mean(e_alt**2)))
        if float(per_sweep.mean()) <= margin and rmse <= (1 + tolerance) * float(np.sqrt(np.mean(e_final**2))):
            differs, how = tell_apart(alt, names)
            found.append(Equivalent(f.effects, f, rmse, f.rmse, differs, how))
    return sorted(found, key=lambda q: (len(q.effects), q.heldout_rmse))
