"""Serialisation of the loop report: JSON (the API) and a readable HTML page."""

from __future__ import annotations

import html
import json
from dataclasses import asdict

import numpy as np
import plotly.io as pio

from bifac3_model.identification.static_loop.fit import BASE
from bifac3_model.identification.static_loop.outliers import criterion
from bifac3_model.identification.static_loop.report import LoopReport
from bifac3_model.identification.supply_loop.report import REPLAY_NOTE

from .plots import loop_figures, supply_loop_figures


def _finite(x):
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    return x


def fit_dict(f) -> dict:
    """A FitResult as JSON: params, stderr, correlation, rmse, warnings (the schema FitOut)."""
    return {
        "params": {n: float(v) for n, v in zip(f.names, f.values, strict=True)},
        "stderr": {n: float(v) for n, v in zip(f.names, f.stderr, strict=True)},
        "correlation": {"names": list(f.names), "matrix": np.round(f.correlation, 6).tolist()},
        "rmse": f.rmse,
        "warnings": list(f.warnings),
    }


def _metrics(m) -> dict:
    return {k: _finite(v) for k, v in asdict(m).items()}


def model_dict(f) -> dict:
    """The fitted model, ready for POST /api/v1/forces (add ``geometry`` and ``points``): what the
    test bench reads (``measured``: sensor effects applied, the force averaged over the noise of
    the measured pressures as in the fit). For the force the actuator exerts in an application,
    send ``measured`` false and ``pressure_noise`` [0, 0]."""
    return {"model": "identified", "identified": f.params.as_dict(), "effects": [e.as_dict() for e in f.effects],
            "measured": True, "pressure_noise": [float(s) for s in f.noise]}


def geometry_check_dict(g) -> dict | None:
    """The fit with the fibre length free (the schema GeometryCheckOut), None when not made."""
    if g is None:
        return None
    return {"suspected": g.suspected, "explains": g.explains, "unphysical": list(g.unphysical),
            "declared": {"L_fe": g.declared[0], "L_fc": g.declared[1]},
            "fitted": {"L_fe": g.fitted[0], "L_fc": g.fitted[1]}, "scale": g.scale, "scale_stderr": g.scale_stderr,
            "identified": g.params.as_dict(), "heldout_rmse": g.heldout_rmse,
            "heldout_rmse_final": g.heldout_rmse_final}


def report_dict(rep: LoopReport, *, figures: bool = True) -> dict:
    final_params = dict(zip(rep.final.names, rep.final.values, strict=True))
    final_se = dict(zip(rep.final.names, rep.final.stderr, strict=True))
    effects = []
    for e, info in zip(rep.final.effects, rep.added, strict=False):
        effects.append({
            "name": e.name,
            "params": {p: float(v) for p, v in zip(e.param_names, e.values, strict=True)},
            "stderr": {p: float(final_se[f"{e.name}.{p}"]) for p in e.param_names},
            "kind": e.kind,
            "evidence": {k: _finite(v) for k, v in info.items() if k != "name"},
        })
    out = {
        "baseline": fit_dict(rep.baseline),
        "final": fit_dict(rep.final),
        "heldout": {"before_rmse": rep.heldout_before.rmse, "after_rmse": rep.heldout_after.rmse,
                    "before": _metrics(rep.heldout_before), "after": _metrics(rep.heldout_after),
                    "n_samples": rep.heldout.n},
        "train": {"before": _metrics(rep.train_before), "after": _metrics(rep.train_after), "n_samples": rep.train.n},
        "effects": effects,
        "rejected": dict(rep.rejected),
        "parameter_movement": {n: {"baseline": float(rep.baseline.value(n)), "baseline_stderr": rep.baseline.error(n),
                                   "final": float(final_params[n]), "final_stderr": float(final_se[n])} for n in BASE},
        "prediction_band_95": {"before_mean": float(rep.band_before.mean()), "after_mean": float(rep.band_after.mean()),
                               "after_max": float(rep.band_after.max())},
        "diagnostics": {"before": {"p_adjusted": rep.diagnostics_before.p_adjusted,
                                   "structure_left": rep.diagnostics_before.structure_left,
                                   "tests": rep.diagnostics_before.tests},
                        "after": {"p_adjusted": rep.diagnostics_after.p_adjusted,
                                  "structure_left": rep.diagnostics_after.structure_left,
                                  "tests": rep.diagnostics_after.tests}},
        "steps": [{"added": s.added, "reason": s.reason, "cv_rmse_current": s.cv_rmse_current,
                   "cv_rmse_data_driven": s.cv_rmse_data_driven, "data_driven_terms": list(s.data_driven_terms),
                   "candidates": [{k: _finite(v) for k, v in asdict(c).items()} for c in s.scores]}
                  for s in rep.steps],
        "physical_explanation": rep.physical_explanation,
        "equivalent_explanations": [
            {"effects": [e.as_dict() for e in q.effects], "heldout_rmse": q.heldout_rmse, "train_rmse": q.train_rmse,
             "differs": list(q.differs), "tell_apart": q.tell_apart} for q in rep.equivalents],
        "outliers": {"threshold": rep.outliers.threshold, "count": rep.outliers.count,
                     "train_indices": rep.outliers.train.tolist(), "heldout_indices": rep.outliers.heldout.tolist()},
        "geometry_check": geometry_check_dict(rep.geometry_check),
        "turns": {"reading": rep.turns, "samples": rep.turn_samples},
        "conclusion": rep.conclusion,
        "model": model_dict(rep.final),
    }
    if figures:
        out["figures"] = {k: json.loads(pio.to_json(f)) for k, f in loop_figures(rep).items()}
    return json.loads(json.dumps(out, default=_finite, allow_nan=True).replace("NaN", "null"))


def _table(rows, header) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def report_html(rep: LoopReport) -> str:
    d = report_dict(rep, figures=False)
    metric_rows = []
    for label, key in (("training", "train"), ("held-out", "heldout")):
        for when in ("before", "after"):
            m = d[key][when]
            metric_rows.append([label, "baseline" if when == "before" else "final", f"{m['rmse']:.3g}",
                                f"{m['rmse_inliers']:.3g}", f"{m['robust_scale']:.3g}",
                                f"{m['mae']:.3g}", f"{m['max_error']:.3g}", f"{m['rmse_percent']:.2f}",
                                f"{m['max_percent']:.2f}", m["n"]])
    effect_rows = [[e["name"], e["kind"], ", ".join(f"{p} = {v:.4g} ± {e['stderr'][p]:.2g}" for p, v in
                                                     e["params"].items()), e["evidence"].get("reason", "")]
                   for e in d["effects"]]
    rejected_rows = [[k, v] for k, v in d["rejected"].items()]
    equivalent_rows = [["; ".join(f"{e['name']} (" + ", ".join(f"{p} = {v:.4g}" for p, v in e["params"].items()) + ")"
                                  for e in q["effects"]), f"{q['heldout_rmse']:.3g}", q["tell_apart"]]
                       for q in d["equivalent_explanations"]]
    move_rows = [[n, f"{v['baseline']:.5g} ± {v['baseline_stderr']:.2g}", f"{v['final']:.5g} ± {v['final_stderr']:.2g}"]
                 for n, v in d["parameter_movement"].items()]
    figs = loop_figures(rep)
    plots = "".join(pio.to_html(f, full_html=False, include_plotlyjs=(i == 0)) for i, f in enumerate(figs.values()))
    style = ("body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;color:#222}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 8px;"
             "text-align:left}th{background:#f3f3f3}")
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>BiFAC3 measured-data loop report</title><style>{style}</style></head><body>
<h1>Measured-data loop report</h1>
<p><strong>{html.escape(d['conclusion'])}</strong></p>
<h2>Errors (N, and % of the measured force range)</h2>
{_table(metric_rows, ["data", "model", "RMSE [N]", "RMSE without outliers [N]", "robust scale [N]", "MAE [N]",
                       "max [N]", "RMSE [%]", "max [%]", "samples"])}
<h2>Outliers</h2>
<p>{_outlier_text(d['outliers'])}</p>
<h2>Effects added</h2>
{_table(effect_rows, ["effect", "kind", "parameters (± standard error)", "evidence"]) if effect_rows else "None."}
<h2>Equivalent explanations</h2>
{_table(equivalent_rows, ["effects (parameters, SI)", "held-out RMSE [N]", "to tell them apart"])
 if equivalent_rows else "<p>None found: no other set of the candidates explains the data as well.</p>"}
<h2>Effects considered and rejected</h2>
{_table(rejected_rows, ["effect", "reason"])}
<h2>How the identified parameters moved</h2>
{_table(move_rows, ["parameter [SI]", "baseline", "final"])}
{_geometry_text(d['geometry_check'])}
<p>95 % prediction band from the parameter uncertainty on the held-out data: mean half-width
{d['prediction_band_95']['after_mean']:.3g} N (baseline {d['prediction_band_95']['before_mean']:.3g} N).</p>
<h2>Warnings</h2><ul>{''.join(f'<li>{html.escape(w)}</li>' for w in d['final']['warnings']) or '<li>none</li>'}</ul>
<h2>Plots</h2>{plots}
</body></html>"""


def _geometry_text(g: dict | None) -> str:
    if g is None:
        return ""
    verdict = "the geometry may be mis-declared" if g["suspected"] else "no sign of a mis-declared fibre length"
    return (f"<p>Fibre length freed (one fit): {1e3 * g['fitted']['L_fe']:.2f} / {1e3 * g['fitted']['L_fc']:.2f} mm "
            f"(L_fe / L_fc) against the declared {1e3 * g['declared']['L_fe']:.2f} / {1e3 * g['declared']['L_fc']:.2f} "
            f"mm ({100 * (g['scale'] - 1):+.2f} % ± {100 * g['scale_stderr']:.2g} %), held-out RMSE "
            f"{g['heldout_rmse']:.3g} N against the final model's {g['heldout_rmse_final']:.3g} N: "
            f"{html.escape(verdict)}.</p>")


def _outlier_text(o: dict) -> str:
    if not o["count"]:
        return f"None: no sample is {criterion(o['threshold'])}."
    def listed(ix):
        return ", ".join(map(str, ix[:50])) + (f" and {len(ix) - 50} more" if len(ix) > 50 else "")
    return html.escape(f"{o['count']} samples are {criterion(o['threshold'])}, and were left out of the fits. "
                       f"Training samples (0-based, in time order): "
                       f"{listed(o['train_indices']) or 'none'}; held-out: {listed(o['heldout_indices']) or 'none'}.")


# --- the supply loop ------------------------------------------------------------------------


def _supply_fit_part(f) -> dict:
    return {"params": {n: float(v) for n, v in zip(f.names, f.values, strict=True)},
            "stderr": {n: _finite(float(v)) for n, v in zip(f.names, f.stderr, strict=True)}, "rmse": f.rmse}


def supply_model_dict(fit) -> dict:
    """The supply side a loop found, ready for the `supply` and `supply_effects` of /identified/*."""
    return {"supply": fit.supply.as_dict(), "supply_effects": [e.as_dict() for e in fit.supply_effects]}


def supply_report_dict(rep, *, figures: bool = True) -> dict:
    """A SupplyLoopReport as JSON (the schema SupplyLoopOut)."""
    se = rep.stderr()
    effects = []
    for e in rep.final.supply_effects:
        if e.name not in rep.effects:
            continue
        ev = rep.evidence[e.name]
        effects.append({"name": e.name, "params": e.params,
                        "stderr": {q: _finite(float(se[f"{e.name}.{q}"])) for q in e.params},
                        "evidence": {"statistic": ev["statistic"], "p_value": ev["p_value"],
                                     "heldout_rmse": ev["heldout_rmse"], "equivalent": list(ev["equivalent"])}})
    correction = None
    if rep.correction is not None:
        c = rep.correction
        correction = {"label": c.label, "terms": list(c.terms),
                      "coefficients": {port: [float(v) for v in c.coefficients[k]] for k, port in
                                       enumerate(("p_c", "p_i", "p_e"))},
                      "heldout_before_rmse": c.heldout_before, "heldout_after_rmse": c.heldout_after}
    runs = [{"run": p.run, "heldout": p.heldout,
             "baseline_rmse": p.rmse("baseline"), "final_rmse": p.rmse("final")} for p in rep.predictions]
    out = {
        "baseline": _supply_fit_part(rep.baseline),
        "final": _supply_fit_part(rep.final),
        "heldout": {"before_rmse": rep.heldout_before, "after_rmse": rep.heldout_after, "noise": rep.noise,
                    "noise_floor": rep.noise_floor,
                    "force_before_rmse": rep.force_before, "force_after_rmse": rep.force_after,
                    "runs": list(rep.heldout_runs), "replayed": REPLAY_NOTE},
        "train_runs": list(rep.train_runs),
        "held_parameters": dict(rep.held_parameters),
        "effects": effects,
        "rejected": dict(rep.rejected),
        "correction": correction,
        "rounds": [{n: {"statistic": s, "p_value": p} for n, (s, p) in r.items()} for r in rep.rounds],
        "conclusion": rep.conclusion,
        "model": supply_model_dict(rep.final),
        "runs": runs,
    }
    if figures:
        out["figures"] = {k: json.loads(pio.to_json(f)) for k, f in supply_loop_figures(rep).items()}
    return json.loads(json.dumps(out, default=_finite, allow_nan=True).replace("NaN", "null"))
