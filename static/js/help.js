// Help on every input: what it is, its symbol and unit, a typical range and where the paper defines it
// (Ferraresi, Franco, Quaglia 2014; equations and sections by number), keyed by the input's id.
// An input that sends a field of the API starts its help with the API's own description of that field,
// read from /openapi.json (written once, in app/quantities.py), in the unit the input is typed in; the
// note after it is the dashboard's (typical and prototype values, what a blank means). installHelp() puts
// each text under its field and links it with aria-describedby, so a screen reader reads it with the
// field and a keyboard user sees it on focus.

/** An input that sends field `field` ("Schema.property" of /openapi.json), shown as `symbol`. */
const api = (field, symbol, note) => ({ field, symbol, note });

export const HELP = {
  "pressure-unit": "Unit of every pressure on screen (gauge pressures). The API always uses Pa.",
  // stage 1: rapid design (section 4, eqs. 12-15)
  "rapid-tensile_force": api("RapidIn.tensile_force", "F_t", "The pull the actuator must give anywhere over the " +
    "working stroke, at the supply pressure; 0 for none. Typical 10 N - 10 kN. Checked at the stroke's short end, " +
    "where tension is weakest (eq. 13)."),
  "rapid-stroke": api("RapidIn.stroke", "s", "From L_max - s to L_max = x_max L_f. Typically 10-30 % of L_f; it " +
    "cannot reach below L/L_f = 2/π (φ = π/2), where the tension force vanishes."),
  "rapid-compressive_force": api("RapidIn.compressive_force", "F_c", "The push needed over the stroke in the " +
    "compression mode chosen; 0 for none. Compression A pushes with p π r_i² (eq. 14); compression B less (eq. 15)."),
  "rapid-compression_mode": "Compression A supplies the central and intermediate chambers (the external one exhausts): " +
    "a pneumatic spring pushing with p π r_i². Compression B supplies all three: weaker, but no valve switching from " +
    "tension's external chamber (section 2, figure 4).",
  "rapid-supply_pressure": api("RapidIn.supply_pressure", "p", "Every force requirement is checked at it. The " +
    "prototype was tested up to 75 kPa (section 6); 100-800 kPa is usual for pneumatics."),
  "rapid-max_outer_diameter": api("RapidIn.max_outer_diameter", "D_max", "The outer diameter is 2 (r_e + bulge of " +
    "the external membrane at the shortest length). Blank: no limit."),
  "rapid-max_length": api("RapidIn.max_length", "L_max limit", "The longest plate distance allowed (x_max L_f). " +
    "Blank: no limit."),
  "rapid-max_reduced_length": api("RapidIn.max_reduced_length", "x_max = L_max / L_f", "How close to the straight " +
    "fibres the actuator works. The models are singular at L = L_f (an inextensible membrane cannot be straight " +
    "under pressure), so 0.9-0.95; must lie between 2/π = 0.637 and 1."),
  "rapid-safety_factor": api("RapidIn.safety_factor", "S ≥ 1", "At every stage's check. 1.2-2 is usual."),
  "rapid-response_time": api("RapidIn.response_time", "t99 limit", "t99: the time a supply step takes to bring the " +
    "force within 1 % of its final value (Table 1), at the stroke's ends. Blank for none."),
  "rapid-criterion": "Which feasible (r, L_f) to recommend: smallest outer diameter, shortest L_max, or smallest " +
    "volume inside the external membrane (air use).",
  "choose-r": api("RapidEvaluateIn.r", "r", "Of the membranes to the plates (section 4). Click the region or type " +
    "a value to evaluate another point."),
  "choose-L_f": api("RapidEvaluateIn.L_f", "L_f", "Of the membranes in an axial section; δ = L_f / r is the slimness " +
    "(figure 10)."),
  // stage 2: detailed design (section 5, eq. 16)
  "detailed-r_e": api("GeometryIn.r_e", "r_e", "r_c < r_i < r_e. Prototype 65.8 mm (section 6)."),
  "detailed-r_i": api("GeometryIn.r_i", "r_i", "Axially free, circumferentially rigid (hypothesis 3). Compression A " +
    "pushes with p π r_i². Prototype 60.1 mm."),
  "detailed-r_c": api("GeometryIn.r_c", "r_c", "Δr = r_e - r_c costs tensile force and stroke (eq. 17, figure 11). " +
    "Prototype 50.1 mm."),
  "detailed-L_fe": api("GeometryIn.L_fe", "L_fe", "In an axial section (eq. 7: L/L_fe = sin φ_e / φ_e). Prototype " +
    "85.6 mm."),
  "detailed-L_fc": api("GeometryIn.L_fc", "L_fc", "The shorter of L_fe, L_fc is the longest plate distance. " +
    "Prototype 85.6 mm."),
  "detailed-pressures": api("DetailedIn.pressures", "p", "Comma separated; up to 10."),
  // stage 3: identified evaluation (sections 6-7, eqs. 1-5, 18-21)
  "identified-k": api("IdentifiedIn.k", "k", "Of the three membranes together: F_k = k (L - L_f + c_m). Prototype " +
    "7.8 N/mm, identified from its measured characteristics."),
  "identified-c_m": api("IdentifiedIn.c_m", "c_m", "F_k = k (L - L_f + c_m). Prototype 5 mm."),
  "identified-c_e": api("IdentifiedIn.c_e", "c_e", "The mean error of the external membrane's connection angle, " +
    "φ_ec = φ_e + c_e; keeps the force finite at L = L_f. Prototype 6.5°."),
  "identified-c_c": api("IdentifiedIn.c_c", "c_c", "The same for the central membrane, φ_cc = φ_c + c_c. " +
    "Prototype 13°."),
  "identified-pressures": api("IdentifiedCharacteristicsIn.pressures", "p", "Of the identified characteristics " +
    "(figure 15: 25, 50, 75 kPa)."),
  "identified-step_pressure": api("StepIn.supply_pressure", "p", "For the isometric step responses (Table 1: " +
    "75 kPa)."),
  "identified-step_x": "Plate distance held during the step, as L/L_f [-] (Table 1: 0.84, 0.88, 0.92).",
  "identified-conductance_c": api("SupplyIn.conductance_c", "C_c", "ISO 6358, of the central chamber's port, " +
    "valve and tubing together (eqs. 1-4). The prototype's were identified from Table 1; take your valve's " +
    "datasheet value (0.1-10 typical), lowered for long tubes."),
  "identified-conductance_i": api("SupplyIn.conductance_i", "C_i", "ISO 6358, of the port, valve and tubing " +
    "together (eqs. 1-4)."),
  "identified-conductance_e": api("SupplyIn.conductance_e", "C_e", "ISO 6358, of the port, valve and tubing " +
    "together (eqs. 1-4)."),
  "identified-critical_pressure_ratio": api("SupplyIn.critical_pressure_ratio", "b", "The downstream/upstream " +
    "pressure below which the flow is choked. 0.2-0.5 for valves; the paper's eq. 2 uses 0.5."),
  "identified-subsonic_index": api("SupplyIn.subsonic_index", "m", "ISO 6358-1:2013: the exponent of the subsonic " +
    "flow; 0.5 is the paper's elliptic law, valves are often 0.2-0.6."),
  "identified-polytropic_index": api("SupplyIn.polytropic_index", "γ", "Of the chambers' air, between 1 " +
    "(isothermal) and 1.4 (adiabatic, fast steps)."),
  "identified-dead_volume_c": api("SupplyIn.dead_volume_c", "V_0c", "Ports, passages in the head: added to the " +
    "chamber's volume from the membrane's arc (eq. 5)."),
  "identified-dead_volume_i": api("SupplyIn.dead_volume_i", "V_0i", "Added to the chamber's volume from the " +
    "membrane's arc (eq. 5)."),
  "identified-dead_volume_e": api("SupplyIn.dead_volume_e", "V_0e", "Added to the chamber's volume from the " +
    "membrane's arc (eq. 5)."),
  "load-mass": api("LoadIn.mass", "m", "The load and the moving head on the plate."),
  "load-stiffness": api("LoadIn.stiffness", "k_s", "Of the load, resisting the plate's motion from its initial " +
    "length; 0 for none."),
  "load-damping": api("LoadIn.damping", "c_s", "Of the load, on the plate's velocity."),
  "load-force": api("LoadIn.external_force", "F_ext", "On the plate; positive pulls the plates apart."),
  "load-mode": "Which chambers the supply step pressurises: tension (intermediate and external), compression A " +
    "(central and intermediate), compression B (all three).",
  "load-pressure": "Step of the supply pressure [kPa or bar, gauge] at t = 10 ms.",
  "load-L0": api("SimulateIn.L0", "L_0", "It must lie below the fibre length. Follows 0.88 L_f until you set it."),
  "load-duration": api("SimulateIn.duration", "t_end", "From t = 0; the supply step comes at 10 ms. 0.3 s shows " +
    "the prototype settle."),
  "csv-file": "A static campaign (t, L, p_c, p_i, p_e, F) for the measured-data loop, or recorded supply transients " +
    "(with run and ps_* columns) for the supply loop. Units by column suffix (_mm, _kPa, _N...).",
  "dataset-select": "A dataset stored earlier; the loop runs on it with the detailed design's geometry.",
  // studies: Monte Carlo over manufacturing tolerances
  "study-samples": "Actuators drawn [-]: each is the current design with every toleranced quantity drawn from a " +
    "normal distribution about its value. 10 000 give the 5 and 95 % percentiles to about 1 % of the spread.",
  "study-tol_r": "Standard deviation of each radius r_e, r_i, r_c [mm] (independent). A turned or moulded part " +
    "holds about 0.05-0.2 mm. Drawn radii out of order (r_c < r_i < r_e) are left out and counted.",
  "study-tol_L": "Standard deviation of each fibre length L_fe, L_fc [mm]. An actuator whose fibres come out shorter " +
    "than the plate distance studied cannot reach it and is left out (counted).",
  "study-tol_angle": "Standard deviation of the angle corrections c_e, c_c [deg] of eqs. (19)-(20): the spread of the " +
    "membranes' connection angles between units (the paper identified 6.5 and 13 deg on its prototype).",
  "study-tol_k": "Standard deviation of the membranes' axial stiffness k of eq. (18) [% of its value]: the rubber's " +
    "spread between batches, typically 3-10 %.",
  "study-x": "The plate distance studied, as L/L_f [-] of the nominal design: the force at the supply pressure and the " +
    "isometric step (Table 1) are computed there (tolerances: in each of the three modes).",
  "study-pressure": "Supply pressure [kPa or bar, gauge]: the force is taken at it and the step goes from ambient to it.",
  "study-kind": "Tolerances: Monte Carlo of the manufacturing spread. Sensitivity: which quantity moves the force and " +
    "t99 most. Pareto front: the best trade-offs between two objectives among designs meeting stage 1's " +
    "requirements. Valve sizing: the smallest port conductance for a target t99.",
  "study-method": "Sobol: the share of the output's variance each input explains alone (S1) and with its " +
    "interactions (ST), 0 to 1. Morris: a cheaper screening, the mean absolute effect of moving each input across " +
    "its range (mu*, in the output's unit) and its spread (sigma: nonlinear or interacting).",
  "study-sens_samples": "Sobol: the base sample N, a power of 2 (512 -> N (inputs + 2) model runs; the intervals " +
    "shrink as 1/sqrt(N)). Morris: trajectories, each inputs + 1 runs (20-100 usual).",
  "study-sens_mode": "The mode whose force at the supply pressure and isometric step t99 are the outputs.",
  "study-sens_r": "Each radius r_e, r_i, r_c varies uniformly over its value ± this [mm]; 0: kept fixed. The radii " +
    "must stay in order over the whole box, else the study names the one that overlaps.",
  "study-sens_L": "Each fibre length varies over ± this [mm]; 0: kept fixed. The fibres must stay longer than the " +
    "plate distance studied.",
  "study-sens_angle": "Each angle correction c_e, c_c varies over ± this [deg]; 0: kept fixed.",
  "study-sens_k": "The stiffness k varies over ± this [% of its value]; 0: kept fixed.",
  "study-obj_x": "The first objective (x axis). Forces are the smallest over stage 1's working stroke; t99 the " +
    "slowest of tension and the compression mode at both ends of the stroke; air per cycle is free air.",
  "study-obj_y": "The second objective (y axis); it must differ from the first.",
  "study-population": "Designs per generation of NSGA-II (pymoo); 40 is enough for two objectives.",
  "study-generations": "Generations of NSGA-II: more find a better spread front and take longer (40 x 40 designs " +
    "take a few seconds).",
  "study-target_tension": "The t99 tension must reach [ms]; blank: do not size tension. Ports i and e are scaled " +
    "together.",
  "study-target_compression_a": "The t99 compression A must reach [ms]; blank: not sized. Ports c and i.",
  "study-target_compression_b": "The t99 compression B must reach [ms]; blank: not sized. All three ports.",
  "study-use_loop": "Instead of the k tolerance above: k, c_m, c_e and c_c drawn jointly from a normal distribution " +
    "with the mean and covariance of the last loop's final fit (its standard errors and correlation, Measured data " +
    "tab), centred on its fitted values rather than on stage 3's. The fit's effects (friction and the like) are not " +
    "in the studies' model and are left out.",
  "study-store": "Also keep the result with the opened design (its content.results.studies, the newest 20), so it " +
    "travels with the design's export.",
  "design-name": "Name shown in the list of saved designs and on its report (any text; shown as text).",
  "design-import": "A design exported earlier as JSON (Export); it is saved as a new design.",
};

const OPENAPI_TIMEOUT_MS = 5000;

/** "Schema.property" -> the API's description of it, from /openapi.json; {} when the document cannot be had
 * (the help then shows the symbol, the input's unit and the note). */
async function apiDescriptions() {
  try {
    const r = await fetch("openapi.json", { signal: AbortSignal.timeout(OPENAPI_TIMEOUT_MS) });
    if (!r.ok) return {};
    const schemas = (await r.json()).components.schemas;
    const out = {};
    for (const [name, schema] of Object.entries(schemas)) {
      for (const [field, property] of Object.entries(schema.properties || {})) {
        if (property.description) out[`${name}.${field}`] = property.description;
      }
    }
    return out;
  } catch {
    return {};
  }
}

const DESCRIPTIONS = await apiDescriptions();

/** The unit input `el` is typed in: its data-unit, or the page's pressure units for a pressure. */
function screenUnit(el) {
  const q = el.dataset.quantity;
  if (q === "pressure" || q === "pressure-list") {
    const units = [...document.querySelectorAll("#pressure-unit option")].map((o) => o.value);
    return `${units.join(" or ")}, gauge`;
  }
  return el.dataset.unit || null;
}

/** The help of input `el` from its entry: a text, or the API's description of its field in the input's unit
 * followed by the note. */
export function helpText(el, entry) {
  if (typeof entry === "string") return entry;
  const unit = screenUnit(el);
  const described = DESCRIPTIONS[entry.field];
  if (!described) return `${entry.symbol}${unit ? ` [${unit}]` : ""}: ${entry.note}`;
  // the API's unit is SI, in the first bracket ("[m]", "[Pa gauge]"); the input's replaces it
  const text = unit ? described.replace(/\[[^\]]+\]/, `[${unit}]`) : described;
  const lower = /^[A-Z][a-z]/.test(text) ? text[0].toLowerCase() + text.slice(1) : text;
  return `${entry.symbol}: ${lower}. ${entry.note}`;
}

/** Every input and select of the page gets its help text; returns how many were installed. */
export function installHelp(root = document) {
  let n = 0;
  for (const el of root.querySelectorAll("input[id], select[id]")) {
    const entry = HELP[el.id];
    if (!entry) continue;
    const id = `help-${el.id}`;
    if (!document.getElementById(id)) {
      const span = document.createElement("span");
      span.className = "help";
      span.id = id;
      span.textContent = helpText(el, entry);
      (el.closest(".field") || el.parentElement).appendChild(span);
    }
    const described = (el.getAttribute("aria-describedby") || "").split(" ").filter(Boolean);
    if (!described.includes(id)) el.setAttribute("aria-describedby", [...described, id].join(" "));
    n += 1;
  }
  return n;
}
