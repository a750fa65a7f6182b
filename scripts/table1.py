"""Print Table 1 of the paper against the prototype preset (markdown), for docs/model.md."""

from __future__ import annotations

import bifac3_model as bm


def main() -> None:
    P = bm.PROTOTYPE
    print("| mode | L/L_f | paper t99 [ms] | model t99 [ms] | error |")
    print("|---|---|---|---|---|")
    for mode, x, t_paper in bm.TABLE_1:
        r = bm.step_response(P.geometry, P.identified, P.supply, mode=mode, supply_pressure=75e3, L=x * P.geometry.L_f)
        print(f"| {mode} | {x:.2f} | {t_paper * 1e3:.0f} | {r.t99 * 1e3:.2f} | {(r.t99 / t_paper - 1) * 100:+.2f} % |")


if __name__ == "__main__":
    main()
