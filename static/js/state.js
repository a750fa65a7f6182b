// The dashboard's state: what the URL hash holds (every form, the tab, the unit, the chosen point, the
// overlays and comparisons, the loops' models), the render times, and the end-to-end tests' view of them.
import { status } from "./dom.js";

export const state = {
  tab: "rapid", unit: "kPa", chosen: null, effects: [], supplyModel: null, datasetId: "", overlays: [], compare: [],
  rapid: null, detailed: null, identified: null, load: null,
};
export const timing = { lastInputAt: 0, lastRender: {} };

/** For the end-to-end tests only: tests/e2e read window.bifac3.state, .timing and the last loop report,
 * study body and study result (data.js and studies.js set those three here); the dashboard never reads it. */
export const forTests = { state, timing };
window.bifac3 = forTests;

export function saveUrl() {
  const s = JSON.stringify(state);
  history.replaceState(null, "", `#${encodeURIComponent(s)}`);
}

/** The state from the URL hash, if it holds one: true when it did. */
export function loadUrl() {
  if (!location.hash || location.hash.length < 3) return false;
  try {
    Object.assign(state, JSON.parse(decodeURIComponent(location.hash.slice(1))));
    return true;
  } catch {
    status("The link could not be read; starting from the defaults.");
    return false;
  }
}
