"""Worked example of the measured-data loop on the prototype preset (docs/measured_data.md).

A synthetic campaign of the prototype (section 6 geometry and identified parameters) with two
effects the model is not told about - friction of 15 N and a load cell reading 2 % high - and a
second campaign, never seen by the loop, as held-out data. Prints the markdown tables.
"""

from __future__ import annotations

import sys

import bifac3_model as bm
from bifac3_model.identification.static_loop.run import run_loop
from bifac3_model.model.effects import Effect

EFFECTS = [Effect("friction", (15.0,)), Effect("load_cell_gain", (0.02,))]


def main() -> None:
    P = bm.PROTOTYPE
    train, _ = bm.synthetic_campaign(P.geometry, P.identified, EFFECTS, seed=11)
    held, _ = bm.synthetic_campaign(P.geometry, P.identified, EFFECTS, seed=12)
    rep = run_loop(train, P.geometry, heldout=held)
    if len(sys.argv) > 1:
        from app.report import report_html

        open(sys.argv[1], "w").write(report_html(rep))
    print(rep.conclusion, "\n")
    print("| data | model | RMSE [N] | MAE [N] | max [N] | RMSE [% of range] |")
    print("|---|---|---|---|---|---|")
    for label, before, after in (("training", rep.train_before, rep.train_after),
                                 ("held-out", rep.heldout_before, rep.heldout_after)):
        for name, m in (("baseline", before), ("final", after)):
            print(f"| {label} | {name} | {m.rmse:.2f} | {m.mae:.2f} | {m.max_error:.1f} | {m.rmse_percent:.3f} |")
    print("\n| effect | parameter | injected | recovered |")
    print("|---|---|---|---|")
    truth = {e.name: e.values for e in EFFECTS}
    for e in rep.final.effects:
        for p, v, t in zip(e.param_names, e.values, truth.get(e.name, ()), strict=False):
            print(f"| {e.name} | {p} | {t:g} | {v:.4g} ± {rep.final.error(f'{e.name}.{p}'):.2g} |")
    print("\n| parameter | true | baseline | final |")
    print("|---|---|---|---|")
    true = P.identified.as_dict()
    for n in ("k", "c_m", "c_e", "c_c"):
        print(f"| {n} | {true[n]:.5g} | {rep.baseline.value(n):.5g} ± {rep.baseline.error(n):.2g} | "
              f"{rep.final.value(n):.5g} ± {rep.final.error(n):.2g} |")
    print("\nrejected:")
    for k, v in rep.rejected.items():
        print(f"- {k}: {v}")


if __name__ == "__main__":
    main()
