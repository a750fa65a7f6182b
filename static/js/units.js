// Engineering units on screen, SI in the API. The factors come from the server (GET /api/v1/units),
// so the conversion table lives in one place (app/units.py).
let TABLE = null;
let pressureUnit = "kPa";

/** The table from the server; ``fetcher`` sends the request (the dashboard's carries its API token). */
export async function loadUnits(fetcher = fetch) {
  const r = await fetcher("api/v1/units");
  TABLE = await r.json();
  return TABLE;
}

// The same table when the page already has it (the design report embeds it: a report saved as a file
// has no server to ask).
export function useUnits(table) { TABLE = table; }

export function setPressureUnit(u) { pressureUnit = u; }
export function getPressureUnit() { return pressureUnit; }

export function factor(quantity, unit) {
  if (quantity === "pressure" || quantity === "pressure-list") return TABLE.pressure[unit || pressureUnit];
  return TABLE[quantity][unit];
}

export function toSI(value, quantity, unit) { return value * factor(quantity, unit); }
export function fromSI(value, quantity, unit) { return value / factor(quantity, unit); }

// Format a number for display with a sensible number of significant digits.
export function fmt(v, digits = 4) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "–";
  return Number(v.toPrecision(digits)).toString();
}
