// Stale results: a result whose inputs changed and could not be recomputed (an invalid input, an
// infeasible request) is greyed with the reason on it until it is recomputed.
import { $ } from "./dom.js";

/** A tab's result boxes: its figures, results and checks. */
export function staleBoxes(panel) {
  return [...$(`panel-${panel}`).querySelectorAll("figure, .result, .check")];
}

export function markStale(panel, reason, boxes = staleBoxes(panel)) {
  for (const box of boxes) {
    box.classList.add("stale-box", "stale");
    let r = box.querySelector(":scope > .stale-reason");
    if (!r) {
      r = document.createElement("p");
      r.className = "stale-reason";
      r.setAttribute("role", "status");
      box.prepend(r);
    }
    r.textContent = `Out of date: ${reason}`;
  }
}

export function clearStale(panel, boxes = staleBoxes(panel)) {
  for (const box of boxes) box.classList.remove("stale");
}
