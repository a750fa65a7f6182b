// The design explorer: forms -> REST API -> plots, one module per tab (rapid, detailed, identified,
// data, studies, designs) around the state in state.js, which the URL hash holds whole. This module
// starts the dashboard: the state from the link, each tab's handlers, the first computation.
import * as api from "./api.js";
import { installData, refreshDatasets } from "./data.js";
import { installDesigns, refreshDesigns, updateCompare } from "./designs.js";
import { installDetailed } from "./detailed.js";
import { $, status } from "./dom.js";
import { readForm } from "./forms.js";
import { installHelp } from "./help.js";
import { installIdentified, runLoad } from "./identified.js";
import * as plots from "./plots.js";
import { installRapid } from "./rapid.js";
import { updateAll } from "./stages.js";
import { loadUrl, saveUrl, state, timing } from "./state.js";
import { installStudies } from "./studies.js";
import { applyState, installTabBar } from "./tabs.js";
import { loadUnits } from "./units.js";

/** The toolbar: the pressure unit, the link to this view, help on every field. */
function installToolbar() {
  $("pressure-unit").addEventListener("change", () => {
    state.rapid = readForm("rapid-form"); state.detailed = readForm("detailed-form");
    state.identified = readForm("identified-form"); state.load = readForm("load-form");
    state.unit = $("pressure-unit").value;
    applyState();
    updateAll();
  });
  $("copy-link").addEventListener("click", async () => {
    saveUrl();
    try { await navigator.clipboard.writeText(location.href); status("Link copied."); }
    catch { status(`Link: ${location.href}`); }
  });
  $("show-help").addEventListener("click", () => {
    const on = document.body.classList.toggle("show-help");
    $("show-help").setAttribute("aria-pressed", String(on));
  });
}

async function main() {
  await loadUnits(api.raw);
  const restored = loadUrl();
  if (!restored) {
    state.rapid = readForm("rapid-form");
    state.detailed = readForm("detailed-form");
    state.identified = readForm("identified-form");
    state.load = readForm("load-form");
  }
  applyState();
  installTabBar();
  installRapid();
  installDetailed();
  installIdentified();
  installData();
  installStudies();
  installDesigns();
  installToolbar();
  plots.installTools();
  plots.followTheme();
  installHelp();
  await Promise.all([updateAll(), refreshDatasets(), refreshDesigns().then(updateCompare), runLoad()]);
  timing.firstPlotAt = performance.now();
  status("Ready.");
  document.body.dataset.ready = "1";
}

main().catch((err) => { status(`The dashboard could not start: ${err.message}`); });
