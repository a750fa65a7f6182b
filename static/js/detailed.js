// Stage 2, detailed design: the ideal model's characteristics of the geometry, its stroke, working
// range and warnings, the check, and the saved designs overlaid on its curves.
import * as api from "./api.js";
import { updateCheck } from "./check.js";
import { $, debounce } from "./dom.js";
import { inUserUnits, warningRanges } from "./format.js";
import { clearErrors, readForm, showErrors, writeForm } from "./forms.js";
import { detailedBody } from "./inputs.js";
import * as plots from "./plots.js";
import { clearStale, markStale, staleBoxes } from "./stale.js";
import { saveUrl, state, timing } from "./state.js";
import { fmt, fromSI, getPressureUnit } from "./units.js";

/** The load simulation's initial length follows the geometry (0.88 of the shorter fibre length)
 * until the user sets it, and whenever it no longer lies below the fibre length. */
function syncLoadDefaults() {
  const g = state.detailed || {};
  const Lf = Math.min(g.L_fe, g.L_fc);
  if (!(Lf > 0)) return;
  const v = readForm("load-form");
  if (state.loadL0Auto !== false || !(v.L0 < Lf)) {
    writeForm("load-form", { L0: Math.round(0.88 * Lf * 1e4) / 1e4 });
    state.loadL0Auto = true;
    state.load = readForm("load-form");
  }
}

/** A headline force with where it is reached, in the units on screen. */
function forceAt(F, at) {
  if (!at) return "none";
  return `${fmt(F, 4)} N (${plots.modeLabel(at.mode)}, ${fmt(fromSI(at.pressure, "pressure"), 3)} ${getPressureUnit()}, `
    + `L = ${fmt(at.L * 1e3, 4)} mm)`;
}

export async function updateDetailed() {
  clearErrors("detailed-form");
  $("detailed-summary").textContent = "";
  state.detailed = readForm("detailed-form");
  syncLoadDefaults();
  saveUrl();
  let out;
  try {
    out = await api.post("api/v1/detailed/characteristics", detailedBody());
  } catch (err) {
    showErrors("detailed-form", "detailed", err, $("detailed-summary"));
    markStale("detailed", `not recomputed (${inUserUnits(err.message)})`,
              staleBoxes("detailed").filter((b) => b.id !== "detailed-summary"));
    return;
  }
  clearStale("detailed");
  $("detailed-summary").innerHTML = "";
  const t = document.createElement("table");
  t.className = "table";
  t.id = "detailed-table";
  for (const [k, v] of [
    ["tensile stroke (ideal model)", `${fmt(out.stroke * 1e3)} mm`],
    ["tensile stroke (rapid estimate)", `${fmt(out.rapid_stroke * 1e3)} mm`],
    ["stroke lost to Δr = r_e − r_c", `${fmt(out.stroke_loss * 1e3)} mm`],
    ["working range (the tensile stroke, up to 0.95 L_f)",
     `L = ${fmt(out.force_range.L_min * 1e3, 4)}–${fmt(out.force_range.L_max * 1e3, 4)} mm`],
    ["largest tensile force in it", forceAt(out.force_range.max_tensile, out.force_range.at_tensile)],
    ["largest compressive force in it", forceAt(out.force_range.max_compressive, out.force_range.at_compressive)],
  ]) { const tr = t.insertRow(); tr.insertCell().textContent = k; tr.insertCell().textContent = v; }
  $("detailed-summary").appendChild(t);
  const ul = $("detailed-warnings");
  ul.innerHTML = "";
  const byCode = {};
  for (const [mode, list] of Object.entries(out.curves)) {
    for (const c of list) {
      for (const w of c.warnings) {
        const entry = byCode[w.code] || (byCode[w.code] = { message: w.message, where: [] });
        entry.where.push(`${plots.modeLabel(mode)} at ${fmt(fromSI(c.pressure, "pressure"), 3)} ${getPressureUnit()}, `
          + `${w.count} of ${c.L.length} points, ${warningRanges(w)}`);
      }
    }
  }
  for (const [code, e] of Object.entries(byCode)) {
    const li = document.createElement("li");
    li.textContent = `⚠ ${code}: ${e.message}. Concerns: ${e.where.join("; ")}.`;
    ul.appendChild(li);
  }
  const overlays = [];
  for (const o of state.overlays) {
    try {
      const d = await api.get(`api/v1/designs/${o.id}`);
      if (d.content.detailed) overlays.push({ name: d.name, out: await api.post("api/v1/detailed/characteristics", d.content.detailed) });
    } catch { /* a deleted design simply drops out of the overlay */ }
  }
  await updateCheck("detailed", { model: "ideal" });
  await plots.detailedCurves("plot-detailed-curves", out, overlays);
  await plots.detailedLoss("plot-detailed-loss", out);
  await plots.bifac2("plot-detailed-bifac2", out);
  timing.lastRender.detailed = performance.now();
}

const debouncedDetailed = debounce(updateDetailed, 30);

export function installDetailed() {
  $("detailed-form").addEventListener("input", () => { timing.lastInputAt = performance.now(); debouncedDetailed(); });
}
