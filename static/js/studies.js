// Studies of the current design, run as jobs: tolerance (Monte Carlo), sensitivity (Sobol, Morris),
// Pareto front and valve sizing; their tables and figures.
import * as api from "./api.js";
import { $, status } from "./dom.js";
import { inUserUnits } from "./format.js";
import { clearErrors, readForm, showErrors, writeForm } from "./forms.js";
import { actuator, rapidBody } from "./inputs.js";
import { cancelJob, followJob } from "./jobs.js";
import * as plots from "./plots.js";
import { updateAll } from "./stages.js";
import { forTests, state } from "./state.js";
import { fmt } from "./units.js";

const OBJECTIVES = {
  outer_diameter: "outer diameter (smallest)", length: "length L_max (shortest)", t99: "t99 (fastest)",
  tensile_force: "smallest tension force (largest)", compressive_force: "smallest push (largest)",
  air_per_cycle: "free air per cycle (least)",
};
const MODE_NAMES = ["tension", "compression_a", "compression_b"];
let openedDesign = null;  // {id, name} of the design last opened or saved: a study can be stored with it
let loopReport = null;  // the last loop's report: the tolerance study may draw from its fit

function showStudyKind() {
  const kind = $("study-kind").value;
  for (const el of $("study-form").querySelectorAll("[data-kinds]")) {
    el.hidden = !el.dataset.kinds.split(" ").includes(kind);
  }
}

/** The tolerance study may draw the identified parameters from the last loop's fit: offer it, with the
 * fitted k and its standard error. */
export function offerLoopToStudies(report) {
  loopReport = report;
  $("study-use_loop").disabled = !report;
  const f = report && report.final;
  $("study-loop-name").textContent = f ? `(k = ${fmt(f.params.k / 1e3, 4)} ± ${fmt(f.stderr.k / 1e3, 2)} N/mm)`
    : "(run the loop in Measured data first)";
}

export function setOpenedDesign(d) {
  openedDesign = d ? { id: d.id, name: d.name } : null;
  $("study-store").disabled = !openedDesign;
  if (!openedDesign) $("study-store").checked = false;
  $("study-store-name").textContent = openedDesign ? `“${openedDesign.name}”` : "(open or save a design first)";
}

/** A deleted design: a study can no longer be stored with it. */
export function designDeleted(id) {
  if (openedDesign && openedDesign.id === id) setOpenedDesign(null);
}

/** The identified parameters of a loop report's final fit and their covariance, for the tolerance
 * study: cov_ij = rho_ij se_i se_j from its correlation matrix and standard errors (SI). */
function loopCovariance(report) {
  if (!report) return null;
  const fit = report.final, names = ["k", "c_m", "c_e", "c_c"].filter((n) => n in fit.stderr);
  const at = names.map((n) => fit.correlation.names.indexOf(n));
  const matrix = names.map((a, i) => names.map((b, j) => {
    const rho = i === j ? 1 : fit.correlation.matrix[at[i]][at[j]];
    return rho * fit.stderr[a] * fit.stderr[b];
  }));
  return { identified: Object.fromEntries(names.map((n) => [n, fit.params[n]])), covariance: { names, matrix } };
}

/** The body of the study chosen in the Studies tab, from its form and the current design. */
function studyBody() {
  const v = readForm("study-form");
  const a = actuator();
  const L = v.x * Math.min(a.geometry.L_fe, a.geometry.L_fc);
  const base = { kind: v.kind, preset: a.preset, geometry: a.geometry, identified: a.identified, supply: a.supply };
  if ($("study-store").checked && openedDesign) base.design_id = openedDesign.id;
  const point = (mode) => ({ mode, L, supply_pressure: v.pressure });
  if (v.kind === "tolerance") {
    const tol = { r_e: v.tol_r, r_i: v.tol_r, r_c: v.tol_r, L_fe: v.tol_L, L_fc: v.tol_L, c_e: v.tol_angle,
                  c_c: v.tol_angle, k: (v.tol_k / 100) * a.identified.k };
    // stage 1's requirements at each mode's point: the force (with the safety factor) and the response time
    const req = rapidBody();
    const need = { tension: req.tensile_force, [req.compression_mode]: req.compressive_force };
    const points = MODE_NAMES.map((mode) => {
      const p = point(mode);
      if (need[mode] > 0) p.force_at_least = need[mode] * req.safety_factor;
      if (req.response_time && mode in need) p.t99_at_most = req.response_time;
      return p;
    });
    const fit = $("study-use_loop").checked ? loopCovariance(loopReport) : null;
    if (fit) {
      for (const n of fit.covariance.names) delete tol[n];
      return { ...base, identified: { ...a.identified, ...fit.identified }, samples: v.samples, tolerances: tol,
               points, covariance: fit.covariance };
    }
    return { ...base, samples: v.samples, tolerances: tol, points };
  }
  if (v.kind === "sensitivity") {
    const g = a.geometry, k = a.identified;
    const half = { r_e: v.sens_r, r_i: v.sens_r, r_c: v.sens_r, L_fe: v.sens_L, L_fc: v.sens_L, c_e: v.sens_angle,
                   c_c: v.sens_angle, k: (v.sens_k / 100) * k.k };
    const nominal = { ...g, k: k.k, c_e: k.c_e, c_c: k.c_c };
    const bounds = Object.fromEntries(Object.entries(half).filter(([, h]) => h > 0)
      .map(([n, h]) => [n, [nominal[n] - h, nominal[n] + h]]));
    return { ...base, method: v.method, samples: v.sens_samples, bounds, points: [point(v.sens_mode)] };
  }
  if (v.kind === "pareto") {
    return { ...base, requirements: rapidBody(), objectives: [v.obj_x, v.obj_y], population: v.population,
             generations: v.generations };
  }
  const targets = Object.fromEntries(MODE_NAMES.filter((m) => v[`target_${m}`] > 0)
    .map((m) => [m, v[`target_${m}`] / 1e3]));
  return { ...base, targets, L, supply_pressure: v.pressure };
}

/** The API's error on the study's body, its fields named as the form's (the sensitivity's samples, a
 * point's L and pressure, the objectives, the targets), so that each message lands next to its field. */
function studyErrorsOnForm(err) {
  const kind = $("study-kind").value;
  const quantities = (p) => ({ r_e: `${p}_r`, r_i: `${p}_r`, r_c: `${p}_r`, L_fe: `${p}_L`, L_fc: `${p}_L`,
                                c_e: `${p}_angle`, c_c: `${p}_angle`, k: `${p}_k` });
  const rename = { L: "x", supply_pressure: "pressure", objectives: "obj_y",
                   ...(kind === "tolerance" ? quantities("tol") : {}),
                   ...(kind === "sensitivity" ? { samples: "sens_samples", mode: "sens_mode", ...quantities("sens") }
                     : {}),
                   ...(kind === "valves" ? { targets: `target_${MODE_NAMES.find((m) => $(`study-target_${m}`).value)
                                                      || "tension"}` } : {}) };
  const field = (name) => rename[name] || name;
  const detail = (err.detail || []).map((d) => ({
    ...d, loc: (d.loc || []).map((x) => field(String(x))),
    msg: String(d.msg).replace(/`([a-zA-Z_.0-9]+)`/g, (_, n) => `\`${field(n.split(".").pop())}\``),
  }));
  return Object.assign(new Error(err.message), { detail });
}

let studyJob = null;
async function runStudy() {
  $("study-error").textContent = "";
  clearErrors("study-form");
  $("run-study").disabled = true;
  try {
    const body = studyBody();
    forTests.lastStudyBody = body;
    let job = await api.post("api/v1/studies", body);
    studyJob = job.id;
    job = await followJob(job, "api/v1/studies", "study", $("study-error"), 300);
    if (job.status === "done") showStudy(job.result);
  } catch (err) {
    showErrors("study-form", "study", studyErrorsOnForm(err), $("study-error"));
  } finally {
    studyJob = null;
    $("run-study").disabled = false;
  }
}

async function cancelStudy() { await cancelJob("api/v1/studies", studyJob, "study", $("study-error")); }

/** Fill the study table: a header row and one row of cells (text, or an element) per entry. */
function studyTable(header, rows) {
  const table = $("study-table");
  table.innerHTML = "";
  const head = table.createTHead().insertRow();
  for (const h of header) {
    const th = document.createElement("th");
    th.textContent = h;
    head.appendChild(th);
  }
  const body = table.createTBody();
  for (const cells of rows) {
    const row = body.insertRow();
    for (const c of cells) {
      const td = row.insertCell();
      if (c instanceof Node) td.appendChild(c); else td.textContent = c;
    }
  }
}

const num = (v, scale = 1, digits = 1) => (v === null || v === undefined ? "–" : (v * scale).toFixed(digits));

/** Open a design of a Pareto front: its geometry in stage 2, its conductance on every port in stage 3. */
async function openParetoDesign(d, index) {
  writeForm("detailed-form", { r_e: d.r_e, r_i: d.r_i, r_c: d.r_c, L_fe: d.L_fe, L_fc: d.L_fc });
  writeForm("identified-form", { conductance_c: d.C, conductance_i: d.C, conductance_e: d.C });
  state.detailed = readForm("detailed-form");
  state.identified = readForm("identified-form");
  status(`Opened design ${index} of the Pareto front: its geometry in stage 2, its port conductance in stage 3.`);
  await updateAll();
}

function showStudy(result) {
  const captions = {
    tolerance: "Median with the 5-95 % range, and the mean, over the drawn actuators.",
    sensitivity: result.method === "sobol"
      ? "Total (ST) and first-order (S1) Sobol indices with their 95 % intervals, largest at the top."
      : "Morris's mu* (mean absolute elementary effect, in the output's unit) with its 95 % interval, and sigma.",
    pareto: "Each point a design that meets the requirements and no other design beats on both objectives; click "
            + "a point to open it.",
    valves: "t99 against the conductance of the ports each mode fills; dotted: the targets; stars: the sized valves.",
  };
  const where = result.engine === "dask" ? "the Dask cluster" : "this server";
  const notes = [...(result.notes || []), ...(result.points || []).flatMap((p) => p.notes.map(
    (n) => `${plots.modeLabel(p.mode)}: ${n}`))];
  $("study-summary").textContent = `${result.stored ? `${result.stored}. ` : ""}Ran on ${where}, `
    + `${result.workers} workers.`;
  $("study-notes").replaceChildren(...notes.map((n) => {
    const li = document.createElement("li");
    li.textContent = inUserUnits(n);
    return li;
  }));
  if (result.kind === "tolerance") {
    studyTable(["Mode", "Valid", "Force p05 [N]", "p50 [N]", "p95 [N]", "mean [N]", "std [N]", "t99 p05 [ms]",
                "p50 [ms]", "p95 [ms]", "Stroke p05 [mm]", "p50 [mm]", "p95 [mm]", "Meets stage 1 [%]"],
               result.points.map((p) => [plots.modeLabel(p.mode), String(p.valid),
                                         ...["p05", "p50", "p95", "mean", "std"].map((k) => num(p.force[k])),
                                         ...["p05", "p50", "p95"].map((k) => num(p.t99[k], 1e3, 2)),
                                         ...["p05", "p50", "p95"].map((k) => num(p.stroke[k], 1e3, 2)),
                                         p.p_meets === null ? "–" : num(p.p_meets, 100, 1)]));
  } else if (result.kind === "sensitivity") {
    const sobol = result.method === "sobol";
    const rows = [];
    for (const o of result.outputs) {
      for (const [name, v] of Object.entries(o.indices)) {
        rows.push(sobol ? [o.output, name, `${num(v.S1, 1, 3)} ± ${num(v.S1_conf, 1, 3)}`,
                           `${num(v.ST, 1, 3)} ± ${num(v.ST_conf, 1, 3)}`]
          : [o.output, name, `${fmt(v.mu_star, 4)} ± ${fmt(v.mu_star_conf, 2)} ${o.unit}`, `${fmt(v.sigma, 4)} ${o.unit}`]);
      }
    }
    studyTable(["Output", "Input", sobol ? "S1" : "mu*", sobol ? "ST" : "sigma"], rows);
  } else if (result.kind === "pareto") {
    studyTable(["", "r_e [mm]", "r_i [mm]", "r_c [mm]", "L_f [mm]", "C [dm^3/(s bar)]", "D [mm]", "L_max [mm]",
                "F_t min [N]", "F_c min [N]", "t99 [ms]", "air [l]"],
               result.designs.map((d, i) => {
                 const open = document.createElement("button");
                 open.type = "button";
                 open.textContent = `Open ${i}`;
                 open.addEventListener("click", () => openParetoDesign(d, i));
                 return [open, num(d.r_e, 1e3, 2), num(d.r_i, 1e3, 2), num(d.r_c, 1e3, 2), num(d.L_fe, 1e3, 2),
                         num(d.C, 1e8, 3), num(d.outer_diameter, 1e3), num(d.length, 1e3), num(d.tensile_force, 1, 0),
                         num(d.compressive_force, 1, 0), num(d.t99, 1e3, 2), num(d.air_per_cycle, 1e3, 3)];
               }));
  } else {
    studyTable(["Mode", "Target [ms]", "Now [ms]", "Factor", "Ports: C [dm^3/(s bar)]", "Ideal orifice [mm]",
                "t99 sized [ms]"],
               result.modes.map((m) => [plots.modeLabel(m.mode), num(m.target, 1e3, 1), num(m.t99_present, 1e3, 1),
                                        m.factor === null ? m.note : m.factor.toFixed(3),
                                        m.conductances ? m.ports.map((p) => `${p} ${num(m.conductances[p], 1e8, 3)}`)
                                          .join(", ") : "–",
                                        m.diameters ? m.ports.map((p) => `${p} ${num(m.diameters[p], 1e3, 2)}`)
                                          .join(", ") : "–",
                                        num(m.t99_check, 1e3, 2)]));
  }
  $("study-caption").textContent = captions[result.kind];
  $("study-plots").hidden = false;
  const figure = result.figures[{ tolerance: "tolerance", sensitivity: "sensitivity", pareto: "pareto",
                                  valves: "valves" }[result.kind]];
  // a figure that sets its own height (one tornado per output) gets it; the others the plot's
  $("plot-study").style.height = figure.layout && figure.layout.height ? `${figure.layout.height}px` : "";
  window.Plotly.purge($("plot-study"));  // a figure of another kind keeps nothing of the last one's layout
  plots.showFigure("plot-study", figure).then((div) => {
    div.removeAllListeners?.("plotly_click");
    if (result.kind === "pareto") {
      div.on("plotly_click", (ev) => {
        const i = ev.points[0].customdata;
        openParetoDesign(result.designs[i], i);
      });
    }
  });
  forTests.lastStudy = result;
}

export function installStudies() {
  $("run-study").addEventListener("click", runStudy);
  $("study-kind").addEventListener("change", showStudyKind);
  $("study-use_loop").addEventListener("change", (e) => { $("study-tol_k").disabled = e.target.checked; });
  for (const id of ["study-obj_x", "study-obj_y"]) {
    for (const [value, label] of Object.entries(OBJECTIVES)) $(id).add(new Option(label, value));
  }
  $("study-obj_y").value = "t99";
  showStudyKind();
  $("study-cancel").addEventListener("click", cancelStudy);
}
