"""Figures built in Python: the measured-data loop report (served as Plotly JSON to the dashboard
and embedded in the HTML report, so each figure is built in this one place)."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from bifac3_model.identification.static_loop.report import LoopReport

MODE_COLOURS = {"tension": "#1f77b4", "compression_a": "#d62728", "compression_b": "#2ca02c",
                "exhausted": "#7f7f7f", "other": "#9467bd"}
MODE_SYMBOLS = {"tension": "circle", "compression_a": "square", "compression_b": "diamond",
                "exhausted": "x", "other": "triangle-up"}


def _layout(fig: go.Figure, title: str) -> go.Figure:
    fig.update_layout(title=title, template="plotly_white", legend={"orientation": "h", "y": -0.2},
                      margin={"l": 60, "r": 20, "t": 50, "b": 60})
    return fig


def measured_vs_model(rep: LoopReport) -> go.Figure:
    h = rep.heldout
    before, after = rep.predict("baseline", h), rep.predict("final", h)
    lo, hi = float(min(h.F.min(), before.min(), after.min())), float(max(h.F.max(), before.max(), after.max()))
    fig = go.Figure()
    fig.add_scatter(x=[lo, hi], y=[lo, hi], mode="lines", name="model = measured",
                    line={"color": "#999", "dash": "dot"})
    fig.add_scatter(x=h.F, y=before, mode="markers", name="baseline model", marker={"symbol": "circle-open", "size": 6})
    fig.add_scatter(x=h.F, y=after, mode="markers", name="final model",
                    marker={"symbol": "circle", "size": 5},
                    error_y={"type": "data", "array": rep.band_after, "visible": True, "thickness": 1})
    fig.update_xaxes(title="measured force [N]")
    fig.update_yaxes(title="model force [N]")
    return _layout(fig, "Held-out data: measured vs model (bars: 95 % band from parameter uncertainty)")


def residuals_before_after(rep: LoopReport) -> go.Figure:
    fig = make_subplots(rows=1, cols=2, shared_yaxes=True, subplot_titles=("baseline", "final"))
    t = rep.train
    modes = t.modes()
    for col, result in ((1, rep.baseline), (2, rep.final)):
        for mode in np.unique(modes):
            sel = modes == mode
            fig.add_scatter(x=t.L[sel] * 1e3, y=result.residuals[sel], mode="markers", name=mode.replace("_", " "),
                            legendgroup=mode, showlegend=col == 1,
                            marker={"color": MODE_COLOURS[mode], "symbol": MODE_SYMBOLS[mode], "size": 5},
                            row=1, col=col)
        fig.update_xaxes(title="L [mm]", row=1, col=col)
    fig.update_yaxes(title="residual, model - measured [N]", row=1, col=1)
    return _layout(fig, "Training residuals against plate distance, by mode")


def residual_structure(rep: LoopReport) -> go.Figure:
    """Mean residual against every diagnostic variable (binned), before and after."""
    names = [n for n in rep.diagnostics_before.tests if rep.diagnostics_before.tests[n]["x"]]
    units = {"L": "L [m]", "fitted_force": "fitted force [N]", "sample_order": "sample", "p_c": "p_c [Pa]",
             "p_i": "p_i [Pa]", "p_e": "p_e [Pa]", "mode": "mode", "direction": "direction",
             "time_between_repeats": "repeated sweeps: t [s]", "direction_x_speed": "direction x residual: speed [m/s]"}
    cols = 4
    rows = -(-len(names) // cols)
    fig = make_subplots(rows=rows, cols=cols, subplot_titles=[units.get(n, n) for n in names],
                        horizontal_spacing=0.06, vertical_spacing=0.18)
    for k, name in enumerate(names):
        r, c = divmod(k, cols)
        for label, diag, style in (("baseline", rep.diagnostics_before, {"dash": "dot", "color": "#ff7f0e"}),
                                   ("final", rep.diagnostics_after, {"color": "#1f77b4"})):
            t = diag.tests[name]
            fig.add_scatter(x=t["x"], y=t["mean"], mode="lines+markers", name=label, legendgroup=label,
                            showlegend=k == 0, line=style,
                            marker={"symbol": "circle-open" if "dash" in style else "circle"},
                            row=r + 1, col=c + 1)
    fig.update_yaxes(title_text="mean residual [N]", col=1)
    fig.update_layout(height=300 * rows)
    return _layout(fig, "Residual against each variable (binned means; p-values in the report)")


def diagnostics_figure(rep: LoopReport) -> go.Figure:
    names = list(rep.diagnostics_before.tests)
    p_b = [max(rep.diagnostics_before.tests[n]["p_value"], 1e-300) for n in names]
    p_a = [max(rep.diagnostics_after.tests[n]["p_value"], 1e-300) for n in names]
    fig = go.Figure()
    fig.add_bar(x=names, y=[-np.log10(p) for p in p_b], name="baseline", marker={"pattern": {"shape": "/"}})
    fig.add_bar(x=names, y=[-np.log10(p) for p in p_a], name="final")
    fig.add_hline(y=-np.log10(rep.diagnostics_before.alpha / len(names)), line_dash="dash",
                  annotation_text="significance (Bonferroni)")
    fig.update_yaxes(title="-log10 p of structure in the residual")
    return _layout(fig, "Residual structure against each variable")


def outliers_figure(rep: LoopReport) -> go.Figure:
    """How far each training sample stands out from its neighbours (the outlier criterion) against
    time, the flagged samples marked."""
    o = rep.outliers
    fig = go.Figure()
    keep = ~o.flagged
    fig.add_scatter(x=o.t[keep], y=o.deviation[keep], mode="markers", name="samples kept",
                    marker={"color": "#1f77b4", "size": 4})
    fig.add_scatter(x=o.t[o.flagged], y=o.deviation[o.flagged], mode="markers",
                    name=f"outliers ({int(o.flagged.sum())})",
                    marker={"color": "#d62728", "symbol": "x", "size": 8})
    for sign in (-1, 1):
        fig.add_hline(y=sign * o.threshold, line_dash="dash", line_color="#d62728")
    fig.update_xaxes(title="time [s]")
    fig.update_yaxes(title="residual minus its neighbours' median / local noise [-]")
    return _layout(fig, f"Training samples: those standing out from their neighbours by more than {o.threshold:.2g} "
                        "noise standard deviations (dashed) are outliers, left out of the fits")


def loop_figures(rep: LoopReport) -> dict[str, go.Figure]:
    return {"measured_vs_model": measured_vs_model(rep), "residuals": residuals_before_after(rep),
            "residual_structure": residual_structure(rep), "diagnostics": diagnostics_figure(rep),
            "outliers": outliers_figure(rep)}


# --- the supply loop ------------------------------------------------------------------------

CHAMBER_COLOURS = {"c": "#d62728", "i": "#1f77b4", "e": "#2ca02c"}
CHAMBER_NAMES = {"c": "central", "i": "intermediate", "e": "external"}
MAX_PLOTTED_SAMPLES = 600
"""Samples per run drawn in the transient overlays (longer runs are thinned evenly)."""


def _run_label(p) -> str:
    return f"run {p.run}" + (" (held out)" if p.heldout else "")


def supply_transients(rep) -> go.Figure:
    """Measured vs model chamber pressures of every run, one run shown at a time (a menu picks it)."""
    fig = go.Figure()
    per_run = 9
    for j, p in enumerate(rep.predictions):
        step = max(1, -(-p.t.size // MAX_PLOTTED_SAMPLES))
        t_ms = (p.t[::step] * 1e3).tolist()  # plain lists: the report's JSON stays readable without Plotly

        def kpa(x, step=step):
            return (x[::step] / 1e3).tolist()

        for k, port in enumerate("cie"):
            colour, name = CHAMBER_COLOURS[port], f"p_{port} ({CHAMBER_NAMES[port]})"
            fig.add_scatter(x=t_ms, y=kpa(p.measured[k]), mode="markers", name=f"{name}, measured",
                            marker={"color": colour, "size": 3, "symbol": ["circle", "square", "diamond"][k]},
                            visible=j == 0, legendgroup=port)
            fig.add_scatter(x=t_ms, y=kpa(p.baseline[k]), mode="lines", name=f"{name}, baseline model",
                            line={"color": colour, "dash": "dot", "width": 1.5}, visible=j == 0, legendgroup=port)
            fig.add_scatter(x=t_ms, y=kpa(p.final[k]), mode="lines", name=f"{name}, final model",
                            line={"color": colour, "width": 2}, visible=j == 0, legendgroup=port)
    n = len(rep.predictions)
    buttons = [{"label": _run_label(p), "method": "update",
                "args": [{"visible": [i // per_run == j for i in range(per_run * n)]},
                         {"title": f"Chamber pressures, {_run_label(p)}: measured (markers), baseline (dotted), "
                                   "final model (solid)"}]} for j, p in enumerate(rep.predictions)]
    fig.update_layout(updatemenus=[{"buttons": buttons, "direction": "down", "x": 1.0, "xanchor": "right",
                                    "y": 1.02, "yanchor": "bottom", "showactive": True}])
    fig.update_xaxes(title="time [ms]")
    fig.update_yaxes(title="gauge pressure [kPa]")
    first = _run_label(rep.predictions[0]) if rep.predictions else ""
    _layout(fig, f"Chamber pressures, {first}: measured (markers), baseline (dotted), final model (solid)")
    fig.update_layout(margin={"t": 90}, title={"y": 0.97})
    return fig


def supply_run_errors(rep) -> go.Figure:
    """RMS chamber-pressure error of every run, baseline and final; held-out runs hatched."""
    labels = [_run_label(p) for p in rep.predictions]
    fig = go.Figure()
    fig.add_bar(x=labels, y=[p.rmse("baseline") / 1e3 for p in rep.predictions], name="baseline model",
                marker={"color": "#ff7f0e", "pattern": {"shape": ["/" if p.heldout else "" for p in rep.predictions]}})
    fig.add_bar(x=labels, y=[p.rmse("final") / 1e3 for p in rep.predictions], name="final model",
                marker={"color": "#1f77b4", "pattern": {"shape": ["/" if p.heldout else "" for p in rep.predictions]}})
    fig.add_hline(y=rep.noise_floor / 1e3, line_dash="dash", annotation_text="noise floor")
    fig.update_yaxes(title="RMS pressure error [kPa]")
    return _layout(fig, "RMS chamber-pressure error per run (hatched: held out)")


def supply_loop_figures(rep) -> dict[str, go.Figure]:
    return {"transients": supply_transients(rep), "run_errors": supply_run_errors(rep)}


def _point_label(p: dict) -> str:
    return f"{p['mode'].replace('_', ' ')}<br>L = {p['L'] * 1e3:.4g} mm, {p['supply_pressure'] / 1e3:.4g} kPa"


def tolerance_figure(result: dict) -> go.Figure:
    """A tolerance study at each working point: the force's spread about its median [N] (the forces of
    the modes differ by far more than their spreads, which one axis of forces would hide), t99 [ms] and
    the tensile stroke at the point's pressure [mm]:
    the 5 to 95 % range as bars, the median and the mean (a study result of app.services.studies)."""
    fig = make_subplots(rows=1, cols=3, subplot_titles=("Force about its median [N]", "t99 [ms]",
                                                        "Tensile stroke [mm]"), horizontal_spacing=0.08)
    points = [p for p in result["points"] if p["valid"]]
    labels = [_point_label(p) for p in points]
    for col, (what, scale) in enumerate((("force", 1.0), ("t99", 1e3), ("stroke", 1e3)), start=1):
        d = [p[what] for p in points]
        centre = np.array([x["p50"] * scale for x in d])
        at = np.zeros(len(d)) if what == "force" else centre
        fig.add_trace(go.Scatter(
            x=labels, y=at, mode="markers", name="median, 5-95 %", legendgroup="median", showlegend=col == 1,
            marker={"color": "#1f77b4", "size": 10},
            error_y={"type": "data", "symmetric": False, "array": np.array([x["p95"] * scale for x in d]) - centre,
                     "arrayminus": centre - np.array([x["p05"] * scale for x in d])}), row=1, col=col)
        fig.add_trace(go.Scatter(x=labels, y=np.array([x["mean"] * scale for x in d]) - (centre - at),
                                 mode="markers", name="mean", legendgroup="mean", showlegend=col == 1,
                                 marker={"color": "#d62728", "symbol": "x", "size": 8}), row=1, col=col)
    return _layout(fig, f"Tolerance study: {result['samples']} actuators drawn")


STUDY_INPUT_UNITS = {"r_e": ("mm", 1e3), "r_i": ("mm", 1e3), "r_c": ("mm", 1e3), "L_fe": ("mm", 1e3),
                     "L_fc": ("mm", 1e3), "k": ("N/mm", 1e-3), "c_m": ("mm", 1e3), "c_e": ("deg", 180 / np.pi),
                     "c_c": ("deg", 180 / np.pi)}
OBJECTIVE_AXES = {"outer_diameter": ("outer diameter [mm]", 1e3), "length": ("length L_max [mm]", 1e3),
                  "tensile_force": ("smallest tension force [N]", 1.0),
                  "compressive_force": ("smallest push [N]", 1.0), "t99": ("t99 [ms]", 1e3),
                  "air_per_cycle": ("free air per cycle [l]", 1e3)}


def sensitivity_figure(result: dict) -> go.Figure:
    """A sensitivity study as a tornado chart per output: Sobol's total (ST) and first-order (S1) indices
    with their 95 % intervals, or Morris's mu* with its interval and sigma, inputs sorted by ST or mu*
    (largest at the top)."""
    outputs = result["outputs"]
    sobol = result["method"] == "sobol"
    fig = make_subplots(rows=len(outputs), cols=1, subplot_titles=[f"{o['output']}" + ("" if sobol else
                                                                                     f" [{o['unit']}]")
                                                                   for o in outputs],
                        vertical_spacing=min(0.12, 0.5 / max(len(outputs), 1)))
    keys = (("ST", "ST_conf", "total ST", "#1f77b4"), ("S1", "S1_conf", "first order S1", "#ff7f0e")) if sobol else \
        (("mu_star", "mu_star_conf", "mu*", "#1f77b4"), ("sigma", None, "sigma", "#ff7f0e"))
    for row, o in enumerate(outputs, start=1):
        names = sorted(o["indices"], key=lambda n: o["indices"][n][keys[0][0]] or 0.0)
        for key, conf, label, colour in keys:
            fig.add_trace(go.Bar(
                y=names, x=[o["indices"][n][key] for n in names], orientation="h", name=label, legendgroup=label,
                showlegend=row == 1, marker={"color": colour},
                error_x=None if conf is None else {"type": "data", "array": [o["indices"][n][conf] for n in names]}),
                row=row, col=1)
    fig.update_layout(barmode="group", height=max(350, 260 * len(outputs)))
    what = f"Sobol indices, N = {result['samples']}" if sobol else f"Morris screening, {result['samples']} trajectories"
    return _layout(fig, f"Sensitivity: {what} ({result['evaluations']} evaluations per point; bars: 95 % intervals)")


def pareto_figure(result: dict) -> go.Figure:
    """The Pareto front of the first two objectives (the others in the hover), one marker per design;
    each marker's customdata is its index in ``result['designs']`` (the dashboard opens it)."""
    a, b = result["objectives"][:2]
    designs = result["designs"]
    (xa, sa), (yb, sb) = OBJECTIVE_AXES[a], OBJECTIVE_AXES[b]
    hover = [", ".join([f"r_e {d['r_e'] * 1e3:.2f} mm", f"r_i {d['r_i'] * 1e3:.2f} mm",
                        f"r_c {d['r_c'] * 1e3:.2f} mm", f"L_f {d['L_fe'] * 1e3:.2f} mm",
                        f"C {d['C'] / 1e-8:.3g} dm^3/(s bar)"]
                       + [f"{OBJECTIVE_AXES[o][0]} {d[o] * OBJECTIVE_AXES[o][1]:.4g}"
                          for o in result["objectives"][2:]])
             for d in designs]
    fig = go.Figure(go.Scatter(x=[d[a] * sa for d in designs], y=[d[b] * sb for d in designs], mode="markers+lines",
                               line={"dash": "dot", "color": "#aaa"}, marker={"size": 9, "color": "#1f77b4"},
                               customdata=list(range(len(designs))), text=hover, name="Pareto-optimal designs",
                               hovertemplate="%{x:.4g}, %{y:.4g}<br>%{text}<extra>design %{customdata}</extra>"))
    fig.update_xaxes(title=xa)
    fig.update_yaxes(title=yb)
    count = f"{len(designs)} design{'' if len(designs) == 1 else 's'}"
    return _layout(fig, f"Pareto front: {count} ({result['generations']} generations of "
                        f"{result['population']}); click a point to open it")


def valve_figure(result: dict) -> go.Figure:
    """t99 against the sonic conductance of the ports each mode fills (log axes), the target and the
    sized point per mode."""
    fig = go.Figure()
    for m in result["modes"]:
        colour = MODE_COLOURS.get(m["mode"], "#333")
        C = np.array(m["curve"]["C"], dtype=float) / 1e-8
        label = m["mode"].replace("_a", " A").replace("_b", " B")
        fig.add_scatter(x=C, y=np.array(m["curve"]["t99"], dtype=float) * 1e3, mode="lines",
                        name=f"{label} (ports {', '.join(m['ports'])})", line={"color": colour})
        fig.add_scatter(x=[C.min(), C.max()], y=[m["target"] * 1e3] * 2, mode="lines", showlegend=False,
                        line={"color": colour, "dash": "dot"}, hoverinfo="skip")
        if m["factor"] is not None:
            first = m["conductances"][m["ports"][0]] / 1e-8
            fig.add_scatter(x=[first], y=[m["t99_check"] * 1e3], mode="markers", name=f"{label} sized",
                            marker={"color": colour, "size": 11, "symbol": "star"})
    fig.update_xaxes(title="sonic conductance C of the first port [dm^3/(s bar)]", type="log")
    fig.update_yaxes(title="t99 [ms]", type="log")
    return _layout(fig, f"Valve sizing at L = {result['L'] * 1e3:.4g} mm, {result['supply_pressure'] / 1e3:.4g} kPa "
                        "(dotted: targets; stars: the sized valves)")
