// The design report's two plots (GET /api/v1/designs/{id}/report, bifac3 report), drawn by the
// dashboard's own figure code from the data the page embeds. body[data-ready="1"] once drawn.
import { useUnits } from "./units.js";
import { detailedCurves, stepResponses } from "./plots.js";

async function drawReport() {
  const data = JSON.parse(document.getElementById("report-data").textContent);
  useUnits(data.units);
  const drawn = [];
  if (data.characteristics) drawn.push(detailedCurves("plot-report-curves", data.characteristics));
  if (Object.keys(data.steps).length) drawn.push(stepResponses("plot-report-steps", data.steps));
  await Promise.all(drawn);
  document.body.dataset.ready = "1";
}

const printButton = document.getElementById("print-report");
if (printButton) printButton.addEventListener("click", () => window.print());
drawReport().catch((err) => {
  document.body.dataset.ready = "error";
  throw err;
});
