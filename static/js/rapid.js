// Stage 1, rapid design: the feasible region of (r, L_f) for the requirements, the recommended or
// chosen point with its margins and check, and figure 10's curves.
import * as api from "./api.js";
import { renderCheck, updateCheck } from "./check.js";
import { updateDetailed } from "./detailed.js";
import { $, debounce } from "./dom.js";
import { inUserUnits } from "./format.js";
import { clearErrors, readForm, showErrors, writeForm } from "./forms.js";
import { actuator, rapidBody } from "./inputs.js";
import * as plots from "./plots.js";
import { clearStale, markStale } from "./stale.js";
import { saveUrl, state, timing } from "./state.js";
import { selectTab } from "./tabs.js";
import { fmt } from "./units.js";

const MARGIN_LABELS = {
  tensile_force: "tensile force", compressive_force: "compressive force", outer_diameter: "outer diameter",
  length: "length", axis_clearance: "central membrane clear of the axis", half_circle: "φ ≤ π/2 over the stroke",
};

function showPoint(p) {
  const g = p.geometry;
  const rows = [
    ["connection radius r", `${fmt(p.r * 1e3)} mm`], ["fibre length L_f", `${fmt(p.L_f * 1e3)} mm`],
    ["slimness δ", fmt(p.delta, 3)], ["working length", `${fmt(p.L_min * 1e3)} – ${fmt(p.L_max * 1e3)} mm`],
    ["starting geometry r_e, r_i, r_c", `${fmt(g.r_e * 1e3)}, ${fmt(g.r_i * 1e3)}, ${fmt(g.r_c * 1e3)} mm`],
    ["outer diameter", `${fmt(p.outer_diameter * 1e3)} mm`],
    ["smallest tensile force (ideal / simplified)", `${fmt(p.tensile_force)} N / ${fmt(p.simplified_tensile_force)} N`],
    ["smallest compressive force (ideal / simplified)",
     `${fmt(p.compressive_force)} N / ${fmt(p.simplified_compressive_force)} N`],
  ];
  for (const [k, m] of Object.entries(p.margins)) {
    rows.push([`margin: ${MARGIN_LABELS[k] || k}`, `${m >= 0 ? "met" : "NOT met"}, ${(m * 100).toFixed(1)} %`]);
  }
  $("rapid-point").innerHTML = "";
  const table = document.createElement("table");
  table.className = "table";
  table.id = "rapid-margins";
  for (const [k, v] of rows) {
    const tr = table.insertRow();
    tr.insertCell().textContent = k;
    tr.insertCell().textContent = v;
  }
  $("rapid-point").appendChild(table);
}

let rapidOut = null;
let shownPoint = null;  // the point the stage 1 table shows: the recommendation or the chosen one
export async function updateRapid() {
  clearErrors("rapid-form");
  $("rapid-message").textContent = "";
  state.rapid = readForm("rapid-form");
  saveUrl();
  try {
    rapidOut = await api.post("api/v1/rapid/size", { ...rapidBody(), n_grid: 81 });
  } catch (err) {
    showErrors("rapid-form", "rapid", err, $("rapid-message"));
    renderCheck("rapid", null, "Not checked: the requirements above are not valid.");
    shownPoint = null;
    markStale("rapid", `not recomputed (${inUserUnits(err.message)})`);
    return;
  }
  clearStale("rapid");
  $("rapid-message").textContent = rapidOut.message;
  let point = rapidOut.recommendation;
  if (state.chosen) {
    try {
      const ev = await api.post("api/v1/rapid/evaluate", { requirements: rapidBody(), ...state.chosen });
      point = ev.point;
      rapidOut.curves = ev.curves;
    } catch (err) {
      state.chosen = null;
      $("rapid-message").textContent += ` (the chosen point was dropped: ${err.message})`;
    }
  }
  if (point) {
    showPoint(point);
    writeForm("choose-form", { r: point.r, L_f: point.L_f });
    let check = rapidOut.check;
    if (state.chosen) {
      try { check = await api.post("api/v1/detailed/check", { geometry: point.geometry, requirements: rapidBody() }); }
      catch (err) { check = null; $("rapid-check-verdict").textContent = inUserUnits(err.message); }
    }
    if (check) renderCheck("rapid", check);
  } else {
    $("rapid-point").innerHTML = "";
    renderCheck("rapid", null, "No point to check: nothing meets the requirements.");
  }
  shownPoint = point;
  await plots.rapidRegion("plot-rapid-region", rapidOut, state.chosen);
  await plots.figure10("plot-rapid-curves", rapidOut.curves);
  if (!point) {  // nothing feasible: figure 10's first curve is no design's
    markStale("rapid", "nothing meets the requirements; the curves are the paper's family around the searched "
              + "slimness, not a design", [$("plot-rapid-curves").closest("figure")]);
  }
  timing.lastRender.rapid = performance.now();
  bindRegionClick();
  if (document.body.dataset.ready) {  // the requirements changed: stages 2 and 3 check against them
    const a = actuator();
    await Promise.all([updateCheck("detailed", { model: "ideal" }),
                       updateCheck("identified", { model: "identified", identified: a.identified, supply: a.supply })]);
  }
}

function bindRegionClick() {
  const el = $("plot-rapid-region");
  if (el.dataset.bound) return;
  el.dataset.bound = "1";
  el.on("plotly_click", (ev) => {
    const pt = ev.points[0];
    state.chosen = { r: pt.x / 1e3, L_f: pt.y / 1e3 };
    updateRapid();
  });
}

const debouncedRapid = debounce(updateRapid, 30);

/** The requirements' form, the keyboard's way to choose a point, and "use this point in stage 2". */
export function installRapid() {
  $("rapid-form").addEventListener("input", () => { timing.lastInputAt = performance.now(); debouncedRapid(); });
  $("rapid-form").addEventListener("input", () => { state.chosen = null; }, { capture: true });
  $("choose-point").addEventListener("click", () => {  // the keyboard's way to pick a point of the region
    clearErrors("choose-form");
    const v = readForm("choose-form");
    if (!(v.r > 0) || !(v.L_f > 0)) { $("err-choose-r").textContent = "give a positive r and L_f"; return; }
    state.chosen = { r: v.r, L_f: v.L_f };
    updateRapid();
  });
  $("rapid-to-detailed").addEventListener("click", () => {
    const p = shownPoint;
    if (!p) return;
    // the starting geometry the rapid stage checked, at the requirement's supply pressure
    writeForm("detailed-form", { ...p.geometry, pressures: [rapidBody().supply_pressure] });
    selectTab("detailed");
    updateDetailed();
  });
}
