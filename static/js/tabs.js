// The tab bar (which panel is shown) and the whole view written from the state.
import { $ } from "./dom.js";
import { writeForm } from "./forms.js";
import { identifiedIsCurrent, updateIdentified } from "./identified.js";
import { saveUrl, state } from "./state.js";
import { setPressureUnit } from "./units.js";

const TABS = ["rapid", "detailed", "identified", "data", "studies", "designs"];

export function selectTab(name) {
  state.tab = name;
  for (const t of TABS) {
    $(`tab-${t}`).setAttribute("aria-selected", String(t === name));
    $(`tab-${t}`).tabIndex = t === name ? 0 : -1;
    $(`panel-${t}`).hidden = t !== name;
  }
  saveUrl();
  window.dispatchEvent(new Event("resize"));
  if (name === "identified" && !identifiedIsCurrent()) updateIdentified();
}

/** The pressure unit, the forms and the tab from the state. */
export function applyState() {
  $("pressure-unit").value = state.unit;
  setPressureUnit(state.unit);
  for (const el of document.querySelectorAll("[data-pressure-unit]")) el.textContent = `[${state.unit}]`;
  writeForm("rapid-form", state.rapid);
  writeForm("detailed-form", state.detailed);
  writeForm("identified-form", state.identified);
  writeForm("load-form", state.load);
  selectTab(state.tab);
}

/** Tabs by click, and by the arrow keys from one to the next. */
export function installTabBar() {
  for (const t of TABS) {
    $(`tab-${t}`).addEventListener("click", () => selectTab(t));
    $(`tab-${t}`).addEventListener("keydown", (e) => {
      const i = TABS.indexOf(t);
      if (e.key === "ArrowRight" || e.key === "ArrowLeft") {
        const next = TABS[(i + (e.key === "ArrowRight" ? 1 : TABS.length - 1)) % TABS.length];
        selectTab(next);
        $(`tab-${next}`).focus();
      }
    });
  }
}
