"""Figures built in Python: the measured-data loop report (served as Plotly JSON to the dashboard
and embedded in the HTML report, so each figure is built in this one place)."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from bifac3_model.identification import LoopReport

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
             "p_i": "p_i [Pa]", "p_e": "p_e [Pa]", "mode": "mode", "direction": "direction"}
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


def loop_figures(rep: LoopReport) -> dict[str, go.Figure]:
    return {"measured_vs_model": measured_vs_model(rep), "residuals": residuals_before_after(rep),
            "residual_structure": residual_structure(rep), "diagnostics": diagnostics_figure(rep)}
