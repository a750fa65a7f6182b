// Stage 3, identified evaluation: the identified model's characteristics, step responses and check
// of the geometry, with the measured-data loops' effects and supply side; and the load simulation.
import * as api from "./api.js";
import { updateCheck } from "./check.js";
import { $, debounce } from "./dom.js";
import { inUserUnits, listWarnings } from "./format.js";
import { clearErrors, readForm, showErrors } from "./forms.js";
import { actuator, detailedBody } from "./inputs.js";
import * as plots from "./plots.js";
import { clearStale, markStale, staleBoxes } from "./stale.js";
import { saveUrl, state, timing } from "./state.js";
import { fmt } from "./units.js";

/** Stage 3's characteristic and step figures and its check (the load simulation has its own button). */
function staleIdentified() {
  return staleBoxes("identified").filter((b) => !b.querySelector("#plot-identified-load"));
}

let identifiedGeometry = null;  // the geometry stage 3 last ran on: a changed one reruns it when its tab opens

/** Whether stage 3 last ran on the current geometry. */
export function identifiedIsCurrent() {
  return identifiedGeometry === JSON.stringify(detailedBody().geometry);
}

let identifiedRun = 0;  // the latest updateIdentified: an older one still waiting on the server gives way to it

export async function updateIdentified() {
  const run = ++identifiedRun;
  identifiedGeometry = JSON.stringify(detailedBody().geometry);
  clearErrors("identified-form");
  state.identified = readForm("identified-form");
  saveUrl();
  const notes = [];
  if (state.effects.length) notes.push(`Augmented model: ${state.effects.map((e) => e.name).join(", ")} (from the measured-data loop).`);
  if (state.supplyModel) {
    const names = state.supplyModel.supply_effects.map((e) => e.name);
    notes.push(`Supply side from the supply loop: fitted port conductances${names.length ? `, ${names.join(", ")}` : ""}.`);
  }
  $("identified-effects").textContent = notes.join(" ");
  const v = state.identified;
  try {
    const { supply_effects: _dynamicOnly, ...statics } = actuator();  // the characteristics are static
    const curves = await api.post("api/v1/identified/characteristics", { ...statics, pressures: v.pressures });
    if (run !== identifiedRun) return;
    await plots.identifiedCurves("plot-identified-curves", curves);
    const L = v.step_x * Math.min(actuator().geometry.L_fe, actuator().geometry.L_fc);
    const modes = ["tension", "compression_a", "compression_b"];
    const answers = await Promise.all(modes.map((mode) => api.post("api/v1/identified/step", {
      ...actuator(), mode, supply_pressure: v.step_pressure, L, n_samples: 601 })));
    const responses = Object.fromEntries(modes.map((m, k) => [m, answers[k]]));  // always in the modes' order
    const a = actuator();
    await updateCheck("identified", { model: "identified", identified: a.identified, supply: a.supply });
    if (run !== identifiedRun) return;
    await plots.stepResponses("plot-identified-step", responses);
    const t = $("identified-t99");
    t.innerHTML = "<tr><th>mode</th><th>t99 [ms]</th><th>final force [N]</th></tr>";
    for (const [mode, r] of Object.entries(responses)) {
      const tr = t.insertRow();
      tr.insertCell().textContent = plots.modeLabel(mode);
      tr.insertCell().textContent = fmt(r.t99 * 1e3, 3);
      tr.insertCell().textContent = fmt(r.F_final, 4);
    }
    const ul = $("identified-step-warnings");
    ul.innerHTML = "";
    for (const [mode, r] of Object.entries(responses)) listWarnings(ul, r.warnings || [], `${plots.modeLabel(mode)}: `);
    timing.lastRender.identified = performance.now();
    clearStale("identified", staleIdentified());
  } catch (err) {
    showErrors("identified-form", "identified", err, $("identified-effects"));
    markStale("identified", `not recomputed (${inUserUnits(err.message)})`, staleIdentified());
  }
}

/** The load simulation: a supply step on the mode's ports against a mass, spring, damper and force. */
export async function runLoad() {
  clearErrors("load-form");
  state.load = readForm("load-form");
  saveUrl();
  const v = state.load;
  const ports = { tension: ["i", "e"], compression_a: ["c", "i"], compression_b: ["c", "i", "e"] }[v.mode];
  const supply_pressures = Object.fromEntries(ports.map((p) => [p, { type: "step", final: v.pressure, time: 0.01 }]));
  try {
    const sim = await api.post("api/v1/identified/simulate", {
      ...actuator(), load: { mass: v.mass, stiffness: v.stiffness, damping: v.damping,
                             external_force: { type: "constant", value: v.force } },
      supply_pressures, duration: v.duration, L0: v.L0, n_samples: 601 });
    await plots.loadSimulation("plot-identified-load", sim);
    const ul = $("load-warnings");
    ul.innerHTML = "";
    listWarnings(ul, sim.warnings);
  } catch (err) {
    showErrors("load-form", "load", err, $("load-warnings"));
  }
}

const debouncedIdentified = debounce(updateIdentified, 60);

export function installIdentified() {
  $("identified-form").addEventListener("input", () => { timing.lastInputAt = performance.now(); debouncedIdentified(); });
  $("load-run").addEventListener("click", runLoad);
  $("load-L0").addEventListener("input", () => { state.loadL0Auto = false; });
}
