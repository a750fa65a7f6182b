// Server text and warnings in the units on screen, shared by the tabs.
import { fmt, fromSI, getPressureUnit } from "./units.js";

/** A server message (SI: m, Pa, m^3) in the units on screen (mm, the pressure unit, cm^3). */
export function inUserUnits(text) {
  const num = "(-?\\d+(?:\\.\\d+)?(?:e[-+]?\\d+)?)";
  return String(text)
    .replace(new RegExp(`${num} m\\^3(?![\\w/])`, "g"), (_, v) => `${fmt(Number(v) * 1e6, 4)} cm^3`)
    .replace(new RegExp(`${num} m(?![\\w^/])`, "g"), (_, v) => `${fmt(Number(v) * 1e3, 4)} mm`)
    .replace(new RegExp(`${num} Pa(?![\\w ]s\\b|\\w)`, "g"),
             (_, v) => `${fmt(fromSI(Number(v), "pressure"), 4)} ${getPressureUnit()}`);
}

/** Every stretch a warning concerns, in the units on screen: L in mm, t in ms. */
export function warningRanges(w) {
  const unit = { L: ["L", 1e3, "mm"], t: ["t", 1e3, "ms"] }[w.axis];
  if (!unit || !w.ranges || !w.ranges.length) return `${w.count} points`;
  const [name, k, u] = unit;
  return `${name} = ` + w.ranges.map(([a, b]) => (a === b ? `${fmt(a * k, 4)}` : `${fmt(a * k, 4)}–${fmt(b * k, 4)}`))
    .join(", ") + ` ${u}`;
}

export function listWarnings(ul, warnings, prefix = "") {
  for (const w of warnings) {
    const li = document.createElement("li");
    li.textContent = `⚠ ${prefix}${w.code} (${warningRanges(w)}): ${w.message}`;
    ul.appendChild(li);
  }
}
