// Designs: saved designs listed, saved, opened, renamed, exported, imported and deleted, overlaid on
// stage 2's curves, compared two to four side by side, and their printable reports.
import * as api from "./api.js";
import { updateDetailed } from "./detailed.js";
import { $, status } from "./dom.js";
import { inUserUnits } from "./format.js";
import { writeForm } from "./forms.js";
import { actuator, detailedBody, rapidBody } from "./inputs.js";
import * as plots from "./plots.js";
import { updateAll } from "./stages.js";
import { saveUrl, state, timing } from "./state.js";
import { designDeleted, setOpenedDesign } from "./studies.js";
import { applyState } from "./tabs.js";
import { fmt, fromSI, getPressureUnit } from "./units.js";

function designContent() {
  return {
    // the supply loop's effects travel in results.state.supplyModel (the actuator's schema has none)
    rapid: rapidBody(), chosen_point: state.chosen || undefined, detailed: detailedBody(),
    identified: (({ supply_effects: _inState, ...a }) => a)(actuator()), results: { state }, notes: "",
  };
}

export async function refreshDesigns() {
  const body = $("design-list").tBodies[0];
  body.innerHTML = "";
  for (const d of await api.getAll("api/v1/designs")) {
    const tr = body.insertRow();
    tr.insertCell().textContent = d.name;
    tr.insertCell().textContent = new Date(d.updated_at).toLocaleString();
    const cb = document.createElement("input");
    cb.type = "checkbox";
    cb.checked = state.overlays.some((o) => o.id === d.id);
    cb.setAttribute("aria-label", `Overlay ${d.name} on the detailed design plot`);
    cb.addEventListener("change", () => {
      state.overlays = cb.checked ? [...state.overlays, { id: d.id }] : state.overlays.filter((o) => o.id !== d.id);
      saveUrl();
      updateDetailed();
    });
    tr.insertCell().appendChild(cb);
    const cmp = document.createElement("input");
    cmp.type = "checkbox";
    cmp.className = "compare-pick";
    cmp.dataset.id = d.id;
    cmp.checked = state.compare.includes(d.id);
    cmp.setAttribute("aria-label", `Compare ${d.name}`);
    cmp.addEventListener("change", () => {
      state.compare = cmp.checked ? [...state.compare, d.id] : state.compare.filter((id) => id !== d.id);
      saveUrl();
      updateCompare();
    });
    tr.insertCell().appendChild(cmp);
    const cell = tr.insertCell();
    const report = document.createElement("a");
    report.href = `api/v1/designs/${encodeURIComponent(d.id)}/report`;
    report.target = "_blank";
    report.rel = "noopener";
    report.textContent = "Report";
    report.setAttribute("aria-label", `Printable report of ${d.name}`);
    report.addEventListener("click", (e) => {  // with a token the page must be fetched with it
      if (!Object.keys(api.authHeaders()).length) return;
      e.preventDefault();
      openReport(d);
    });
    cell.appendChild(report);
    cell.append(" ");
    for (const [label, fn] of [["Open", () => openDesign(d.id)], ["Rename", () => renameDesign(d)],
                               ["Export", () => exportDesign(d)], ["Delete", () => deleteDesign(d)]]) {
      const b = document.createElement("button");
      b.type = "button";
      b.textContent = label;
      b.setAttribute("aria-label", `${label} ${d.name}`);
      b.addEventListener("click", fn);
      cell.appendChild(b);
    }
  }
}

// --- compare: two to four saved designs side by side ------------------------------------------

const COMPARE_ROWS = [
  // [label, value from a summary, unit, better: "low" | "high" | null]
  ["r_e", (s) => s.geometry.r_e * 1e3, "mm", null], ["r_i", (s) => s.geometry.r_i * 1e3, "mm", null],
  ["r_c", (s) => s.geometry.r_c * 1e3, "mm", null], ["L_fe", (s) => s.geometry.L_fe * 1e3, "mm", null],
  ["L_fc", (s) => s.geometry.L_fc * 1e3, "mm", null],
  ["outer diameter", (s) => (s.envelope ? s.envelope.outer_diameter * 1e3 : null), "mm", "low"],
  ["length L_max", (s) => (s.envelope ? s.envelope.length * 1e3 : null), "mm", "low"],
  ["tensile stroke (ideal)", (s) => s.stroke * 1e3, "mm", "high"],
  ["requirement pressure", (s) => (s.forces ? fromSI(s.forces.pressure, "pressure") : null), "pressure", null],
  ["smallest pull over the stroke", (s) => (s.forces ? s.forces.min_tensile : null), "N", "high"],
  ["smallest push over the stroke", (s) => (s.forces ? s.forces.min_compressive : null), "N", "high"],
  ["t99 tension", (s) => ms(s.steps && s.steps.t99.tension), "ms", "low"],
  ["t99 compression A", (s) => ms(s.steps && s.steps.t99.compression_a), "ms", "low"],
  ["t99 compression B", (s) => ms(s.steps && s.steps.t99.compression_b), "ms", "low"],
  ["requirements, ideal model", (s) => verdict(s.check), "", null],
  ["requirements, identified model", (s) => verdict(s.check_identified), "", null],
  ["warnings", (s) => s.warnings.length, "", "low"],
];

function ms(t) { return t === null || t === undefined ? null : t * 1e3; }
function verdict(check) { return check ? (check.pass ? "pass" : `FAIL: ${check.criteria.filter((c) => !c.passed).map((c) => c.name).join(", ")}`) : "no requirements"; }

let compareRun = 0;  // the latest updateCompare: an older one still waiting on the server gives way to it

export async function updateCompare() {
  const run = ++compareRun;
  const box = $("compare");
  const table = $("compare-table");
  const ids = [...state.compare];
  $("compare-message").textContent = "";
  table.innerHTML = "";
  if (ids.length < 2 || ids.length > 4) {
    box.dataset.count = String(ids.length);
    $("compare-message").textContent = ids.length > 4 ? "Compare at most four designs: untick some."
      : "Tick two to four designs to compare them.";
    Plotly.purge($("plot-compare"));
    return;
  }
  let summaries;
  try {
    summaries = await Promise.all(ids.map((id) => api.get(`api/v1/designs/${encodeURIComponent(id)}/summary`)));
  } catch (err) {
    if (run === compareRun) $("compare-message").textContent = `The comparison failed: ${inUserUnits(err.message)}`;
    return;
  }
  if (run !== compareRun) return;
  table.innerHTML = "";
  const head = table.createTHead().insertRow();
  for (const h of ["", ...summaries.map((s) => s.name)]) {
    const th = document.createElement("th");
    th.textContent = h;  // a name is text, never markup
    th.scope = "col";
    head.appendChild(th);
  }
  const body = table.createTBody();
  for (const [label, get, unit, better] of COMPARE_ROWS) {
    const tr = body.insertRow();
    const th = document.createElement("th");
    th.scope = "row";
    th.textContent = unit && unit !== "pressure" ? `${label} [${unit}]` : unit ? `${label} [${getPressureUnit()}]` : label;
    tr.appendChild(th);
    const values = summaries.map(get);
    const numbers = values.filter((v) => typeof v === "number" && Number.isFinite(v));
    const best = better && numbers.length > 1 ? (better === "low" ? Math.min(...numbers) : Math.max(...numbers)) : null;
    values.forEach((v) => {
      const td = tr.insertCell();
      td.textContent = typeof v === "number" ? fmt(v, 4) : v === null || v === undefined ? "–" : String(v);
      if (typeof v === "number" && best !== null && v === best && numbers.some((x) => x !== best)) {
        td.classList.add("best");
        td.setAttribute("aria-label", `${td.textContent}, best`);
      }
    });
    tr.dataset.row = label;
  }
  box.dataset.count = String(ids.length);
  const curves = await Promise.all(summaries.map(async (s) => ({
    name: s.name,
    out: await api.post("api/v1/detailed/characteristics", { geometry: s.geometry,
                                                               pressures: [s.forces ? s.forces.pressure : 150e3] }),
  })));
  if (run !== compareRun) return;
  await plots.compareCurves("plot-compare", curves);
  timing.lastRender.compare = performance.now();
}

/** A design's report when the server needs a token: fetched with it and opened from memory, its
 * links resolved against this server. */
async function openReport(d) {
  const win = window.open("", "_blank");
  try {
    const r = await api.raw(`api/v1/designs/${encodeURIComponent(d.id)}/report`);
    if (!r.ok) throw new Error(`${r.status} ${r.statusText}`);
    const page = (await r.text()).replace("<head>", `<head><base href="${location.origin}/">`);
    win.location = URL.createObjectURL(new Blob([page], { type: "text/html" }));
  } catch (err) {
    if (win) win.close();
    $("design-error").textContent = `The report failed: ${err.message}`;
  }
}

async function saveDesign() {
  $("design-error").textContent = "";
  try {
    const d = await api.post("api/v1/designs", { name: $("design-name").value, content: designContent() });
    setOpenedDesign(d);
    status(`Saved “${d.name}”.`);
    await refreshDesigns();
  } catch (err) { $("design-error").textContent = err.message; }
}

async function openDesign(id) {
  const d = await api.get(`api/v1/designs/${id}`);
  const saved = d.content.results && d.content.results.state;
  if (saved) Object.assign(state, saved);
  applyState();
  setOpenedDesign(d);
  status(`Opened “${d.name}”.`);
  await updateAll();
}

async function renameDesign(d) {
  const name = prompt("New name", d.name);
  if (!name) return;
  const full = await api.get(`api/v1/designs/${d.id}`);
  try {
    await api.put(`api/v1/designs/${d.id}`, { name, content: full.content, version: full.version });
  } catch (err) { $("design-error").textContent = err.message; }
  await refreshDesigns();
}

async function deleteDesign(d) {
  if (!confirm(`Delete “${d.name}”?`)) return;
  await api.del(`api/v1/designs/${d.id}`);
  designDeleted(d.id);
  state.overlays = state.overlays.filter((o) => o.id !== d.id);
  state.compare = state.compare.filter((id) => id !== d.id);
  await refreshDesigns();
  await updateCompare();
}

async function exportDesign(d) {
  const r = await api.raw(`api/v1/designs/${d.id}/export`);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(await r.blob());
  a.download = `${d.name}.bifac3.json`;
  a.click();
}

async function importDesign(file) {
  $("design-error").textContent = "";
  try {
    await api.post("api/v1/designs/import", JSON.parse(await file.text()));
    await refreshDesigns();
  } catch (err) { $("design-error").textContent = `${file.name}: ${err.message}`; }
}

async function loadPreset() {
  const p = await api.get("api/v1/presets/prototype");
  writeForm("detailed-form", { ...p.geometry });
  writeForm("identified-form", { ...p.identified, ...p.supply });
  state.effects = [];
  await updateAll();
}

export function installDesigns() {
  $("design-save").addEventListener("click", saveDesign);
  $("load-preset").addEventListener("click", loadPreset);
  $("design-import").addEventListener("change", (e) => e.target.files[0] && importDesign(e.target.files[0]));
}
