// Measured data: CSV files stored as datasets; a static campaign runs the model-improvement loop, recorded
// transients the supply loop (each a job); their reports, and their models handed to stage 3.
import * as api from "./api.js";
import { $, status } from "./dom.js";
import { readForm, writeForm } from "./forms.js";
import { updateIdentified } from "./identified.js";
import { detailedBody } from "./inputs.js";
import { cancelJob, followJob } from "./jobs.js";
import * as plots from "./plots.js";
import { forTests, saveUrl, state } from "./state.js";
import { offerLoopToStudies } from "./studies.js";
import { selectTab } from "./tabs.js";
import { fmt } from "./units.js";

const datasetKinds = {};
export async function refreshDatasets() {
  const sel = $("dataset-select");
  const list = await api.getAll("api/v1/datasets");
  sel.innerHTML = '<option value="">(none)</option>';
  for (const d of list) {
    datasetKinds[d.id] = d.kind;
    const o = document.createElement("option");
    o.value = d.id;
    o.textContent = d.kind === "transient" ? `${d.name} (${d.n_runs} recorded transients)`
      : `${d.name} (${d.n_samples} samples)`;
    sel.appendChild(o);
  }
  sel.value = state.datasetId || "";
}

async function uploadFile(file) {
  $("data-error").textContent = "";
  const text = await file.text();
  try {
    const d = await api.postText(`api/v1/datasets?name=${encodeURIComponent(file.name)}`, text);
    state.datasetId = d.id;
    await refreshDatasets();
    status(d.kind === "transient" ? `Stored ${d.name}: ${d.n_runs} recorded transients, ${d.n_samples} samples.`
      : `Stored ${d.name}: ${d.n_samples} samples, ${d.sweeps} sweeps.`);
    await runLoop();
  } catch (err) {
    $("data-error").textContent = `${file.name}: ${err.message}`;
  }
}

let lastReport = null;
let loopJob = null;
async function runLoop() {
  $("data-error").textContent = "";
  state.datasetId = $("dataset-select").value;
  saveUrl();
  if (!state.datasetId) { $("data-error").textContent = "Choose a CSV file or a stored dataset first."; return; }
  if (datasetKinds[state.datasetId] === "transient") { await runSupplyLoop(); return; }
  $("run-loop").disabled = true;
  $("loop-report").innerHTML = "";
  try {
    // a job: followed every half second with its progress bar, cancellable
    let job = await api.post("api/v1/loops", { geometry: detailedBody().geometry, dataset_id: state.datasetId });
    loopJob = job.id;
    job = await followJob(job, "api/v1/loops", "loop", $("data-error"), 500);
    if (job.status === "done") {
      lastReport = forTests.lastLoopReport = job.report;
      showReport(lastReport);
      offerLoopToStudies(lastReport);
    }
  } catch (err) {
    $("data-error").textContent = err.message;
  } finally {
    loopJob = null;
    $("run-loop").disabled = false;
  }
}

async function cancelLoop() { await cancelJob("api/v1/loops", loopJob, "loop", $("data-error")); }

function showReport(rep) {
  const box = $("loop-report");
  box.innerHTML = "";
  const p = document.createElement("p");
  p.className = "conclusion";
  p.textContent = rep.conclusion;
  box.appendChild(p);
  const t = document.createElement("table");
  t.className = "table";
  t.id = "loop-metrics";
  t.innerHTML = "<tr><th>data</th><th>model</th><th>RMSE [N]</th><th>RMSE without outliers [N]</th>"
    + "<th>robust scale [N]</th><th>MAE [N]</th><th>max [N]</th><th>RMSE [% of range]</th></tr>";
  for (const [label, key] of [["training", "train"], ["held-out", "heldout"]]) {
    for (const when of ["before", "after"]) {
      const m = rep[key][when];
      const tr = t.insertRow();
      for (const v of [label, when === "before" ? "baseline" : "final", fmt(m.rmse, 3), fmt(m.rmse_inliers, 3),
                       fmt(m.robust_scale, 3), fmt(m.mae, 3), fmt(m.max_error, 3), fmt(m.rmse_percent, 3)])
        tr.insertCell().textContent = v;
    }
  }
  box.appendChild(t);
  const o = document.createElement("p");
  o.id = "loop-outliers";
  o.textContent = rep.outliers.count
    ? `${rep.outliers.count} samples flagged as outliers (standing out from their neighbours in the sweep by more `
      + `than ${fmt(rep.outliers.threshold, 2)} noise standard deviations) and left out of the fits: `
      + `${rep.outliers.train_indices.length} training, `
      + `${rep.outliers.heldout_indices.length} held-out (indices in the JSON report; plot below).`
    : "No outliers.";
  box.appendChild(o);
  const h = document.createElement("h3");
  h.textContent = "Effects added";
  box.appendChild(h);
  const ul = document.createElement("ul");
  ul.id = "loop-effects";
  for (const e of rep.effects) {
    const li = document.createElement("li");
    li.textContent = `${e.name} (${e.kind}): ` + Object.entries(e.params).map(([k, v]) => `${k} = ${fmt(v)} ± ${fmt(e.stderr[k], 2)}`).join(", ")
      + (e.evidence.reason ? ` — ${e.evidence.reason}` : "");
    ul.appendChild(li);
  }
  if (!rep.effects.length) ul.innerHTML = "<li>none</li>";
  box.appendChild(ul);
  if (rep.equivalent_explanations.length) {
    const he = document.createElement("h3");
    he.textContent = "Equivalent explanations (these data cannot tell them apart)";
    box.appendChild(he);
    const ule = document.createElement("ul");
    ule.id = "loop-equivalents";
    for (const q of rep.equivalent_explanations) {
      const li = document.createElement("li");
      li.textContent = q.effects.map((e) => `${e.name} (` + Object.entries(e.params).map(([k, v]) => `${k} = ${fmt(v)}`)
        .join(", ") + ")").join(" + ") + ` — held-out RMSE ${fmt(q.heldout_rmse, 3)} N. To tell apart: ${q.tell_apart}`;
      ule.appendChild(li);
    }
    box.appendChild(ule);
  }
  const h2 = document.createElement("h3");
  h2.textContent = "Considered and rejected";
  box.appendChild(h2);
  const ul2 = document.createElement("ul");
  ul2.id = "loop-rejected";
  for (const [k, v] of Object.entries(rep.rejected)) {
    const li = document.createElement("li");
    li.textContent = `${k}: ${v}`;
    ul2.appendChild(li);
  }
  box.appendChild(ul2);
  $("loop-plots").hidden = false;
  $("supply-plots").hidden = true;
  $("supply-report").innerHTML = "";
  plots.showFigure("plot-loop-measured", rep.figures.measured_vs_model);
  plots.showFigure("plot-loop-residuals", rep.figures.residuals);
  plots.showFigure("plot-loop-structure", rep.figures.residual_structure);
  plots.showFigure("plot-loop-diagnostics", rep.figures.diagnostics);
  plots.showFigure("plot-loop-outliers", rep.figures.outliers);
  $("use-model").hidden = false;
  $("loop-html").hidden = false;
  offerJson("report-json", rep);
}

/** The loop's readable HTML report (the server reruns the loop on the same data: it is deterministic). */
async function downloadLoopHtml() {
  $("data-error").textContent = "";
  try {
    const r = await api.raw("api/v1/identified/loop?format=html", {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ geometry: detailedBody().geometry, dataset_id: state.datasetId }) });
    if (!r.ok) throw new Error((await r.json()).detail?.[0]?.msg || r.statusText);
    const a = document.createElement("a");
    a.href = URL.createObjectURL(await r.blob());
    a.download = "loop-report.html";
    a.click();
  } catch (err) { $("data-error").textContent = `The HTML report failed: ${err.message}`; }
}

// A report's download link: its JSON without the figures (they are in the page).
function offerJson(linkId, rep) {
  const a = $(linkId);
  const { figures, ...rest } = rep;
  a.href = URL.createObjectURL(new Blob([JSON.stringify(rest, null, 2)], { type: "application/json" }));
  a.hidden = false;
}

// The supply loop runs as a job: started here, followed every second, cancellable.
let supplyJob = null;
let lastSupplyReport = null;
async function runSupplyLoop() {
  $("supply-report").innerHTML = "";
  $("supply-plots").hidden = true;
  $("use-supply").hidden = true;
  $("supply-json").hidden = true;
  $("run-loop").disabled = true;
  try {
    const v = readForm("identified-form");
    let job = await api.post("api/v1/jobs/supply-loop", { geometry: detailedBody().geometry, dataset_id: state.datasetId,
                                                          identified: { k: v.k, c_m: v.c_m, c_e: v.c_e, c_c: v.c_c } });
    supplyJob = job.id;
    job = await followJob(job, "api/v1/jobs", "supply", $("data-error"), 1000, false);
    if (job.status === "done") { lastSupplyReport = job.result; showSupplyReport(job.result); }
  } catch (err) {
    $("data-error").textContent = err.message;
  } finally {
    supplyJob = null;
    $("run-loop").disabled = false;
  }
}

async function cancelSupplyLoop() { await cancelJob("api/v1/jobs", supplyJob, "supply", $("data-error")); }

// supply-loop parameters on screen: conductances in dm^3/(s bar), volumes in cm^3, times in ms
const SUPPLY_UNITS = { "m^3/(s Pa)": ["dm³/(s bar)", 1e-8], "m^3": ["cm³", 1e-6], s: ["ms", 1e-3],
                       "Pa s/kg": ["kPa s/g", 1e6], "-": ["", 1] };
function supplyUnit(name) {
  if (name.includes(".")) {
    const p = name.split(".")[1];
    return p === "volume" ? "m^3" : p === "conductance" ? "m^3/(s Pa)" : p === "resistance" ? "Pa s/kg"
      : p === "ratio" ? "-" : "s";
  }
  return name.startsWith("conductance") ? "m^3/(s Pa)" : name.startsWith("dead_volume") ? "m^3" : "-";
}
function supplyValue(name, v, se) {
  const [unit, f] = SUPPLY_UNITS[supplyUnit(name)];
  return `${fmt(v / f, 4)}${se === undefined ? "" : ` ± ${se === null ? "?" : fmt(se / f, 2)}`}${unit ? ` ${unit}` : ""}`;
}

function showSupplyReport(rep) {
  const box = $("supply-report");
  box.innerHTML = "";
  $("loop-report").innerHTML = "";
  $("loop-plots").hidden = true;
  const p = document.createElement("p");
  p.className = "conclusion";
  p.textContent = rep.conclusion;
  box.appendChild(p);
  const h = rep.heldout;
  const t = document.createElement("table");
  t.className = "table";
  t.id = "supply-metrics";
  t.innerHTML = "<tr><th>held-out runs</th><th>model</th><th>RMS pressure error [kPa]</th><th>RMS force error [N]</th></tr>";
  for (const [label, pe, fe] of [["baseline", h.before_rmse, h.force_before_rmse], ["final", h.after_rmse, h.force_after_rmse]]) {
    const tr = t.insertRow();
    for (const v of [h.runs.join(", "), label, fmt(pe / 1e3, 3), fmt(fe, 3)]) tr.insertCell().textContent = v;
  }
  const cap = t.createCaption();
  cap.textContent = `Noise floor (what the true model would make): ${fmt(h.noise_floor / 1e3, 3)} kPa; ` +
    `pressure readings' noise ${fmt(h.noise / 1e3, 3)} kPa.`;
  box.appendChild(t);
  const lists = [["Fitted supply parameters", Object.entries(rep.final.params).filter(([n]) => !n.includes("."))
                   .map(([n, v]) => `${n} = ${supplyValue(n, v, rep.final.stderr[n])}`)],
                 ["Supply effects added", rep.effects.map((e) => `${e.name}: ` + Object.entries(e.params)
                   .map(([k, v]) => `${k} = ${supplyValue(`${e.name}.${k}`, v, e.stderr[k])}`).join(", ")
                   + ` (likelihood-ratio p = ${fmt(e.evidence.p_value, 2)})`
                   + (e.evidence.equivalent.length ? `; explains the data as well as ${e.evidence.equivalent.join(", ")}` : ""))],
                 ["Considered and rejected", Object.entries(rep.rejected).map(([k, v]) => `${k}: ${v}`)]];
  if (rep.correction) lists.splice(2, 0, ["Data-driven correction", [rep.correction.label]]);
  for (const [title, items] of lists) {
    const hh = document.createElement("h3");
    hh.textContent = title;
    box.appendChild(hh);
    const ul = document.createElement("ul");
    for (const text of items.length ? items : ["none"]) {
      const li = document.createElement("li");
      li.textContent = text;
      ul.appendChild(li);
    }
    box.appendChild(ul);
  }
  $("supply-plots").hidden = false;
  plots.showFigure("plot-supply-transients", rep.figures.transients);
  plots.showFigure("plot-supply-errors", rep.figures.run_errors);
  $("use-supply").hidden = false;
  offerJson("supply-json", rep);
}

export function installData() {
  $("csv-file").addEventListener("change", (e) => e.target.files[0] && uploadFile(e.target.files[0]));
  const dz = $("drop-zone");
  dz.addEventListener("dragover", (e) => { e.preventDefault(); dz.classList.add("over"); });
  dz.addEventListener("dragleave", () => dz.classList.remove("over"));
  dz.addEventListener("drop", (e) => { e.preventDefault(); dz.classList.remove("over"); if (e.dataTransfer.files[0]) uploadFile(e.dataTransfer.files[0]); });
  $("run-loop").addEventListener("click", runLoop);
  $("use-model").addEventListener("click", () => {
    if (!lastReport) return;
    state.effects = lastReport.model.effects;
    writeForm("identified-form", lastReport.model.identified);
    selectTab("identified");
    updateIdentified();
  });
  $("supply-cancel").addEventListener("click", cancelSupplyLoop);
  $("loop-cancel").addEventListener("click", cancelLoop);
  $("use-supply").addEventListener("click", () => {
    if (!lastSupplyReport) return;
    state.supplyModel = lastSupplyReport.model;
    selectTab("identified");
    updateIdentified();
  });
  $("loop-html").addEventListener("click", downloadLoopHtml);
}
