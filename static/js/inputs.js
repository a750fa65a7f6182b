// The request bodies the three design stages' forms make: stage 1's requirements, stage 2's
// geometry and pressures, stage 3's actuator (geometry, identified parameters, supply side, effects).
import { readForm } from "./forms.js";
import { state } from "./state.js";

export function rapidBody() {
  const v = readForm("rapid-form");
  return { tensile_force: v.tensile_force ?? 0, stroke: v.stroke, compressive_force: v.compressive_force ?? 0,
           compression_mode: v.compression_mode, supply_pressure: v.supply_pressure,
           max_outer_diameter: v.max_outer_diameter, max_length: v.max_length,
           max_reduced_length: v.max_reduced_length, criterion: v.criterion,
           safety_factor: v.safety_factor ?? 1, response_time: v.response_time };
}

export function detailedBody(values = readForm("detailed-form")) {
  const { pressures, ...geometry } = values;
  return { geometry, pressures };
}

const SUPPLY_FIELDS = ["conductance_c", "conductance_i", "conductance_e", "critical_pressure_ratio", "subsonic_index",
                       "polytropic_index", "dead_volume_c", "dead_volume_i", "dead_volume_e"];

export function actuator() {
  const v = readForm("identified-form");
  const g = detailedBody().geometry;
  const out = { preset: "prototype", geometry: g, identified: { k: v.k, c_m: v.c_m, c_e: v.c_e, c_c: v.c_c },
                supply: Object.fromEntries(SUPPLY_FIELDS.map((n) => [n, v[n]])), effects: state.effects };
  if (state.supplyModel) {  // from the supply loop: the ports it fitted and the supply effects it found
    out.supply = state.supplyModel.supply;
    out.supply_effects = state.supplyModel.supply_effects;
  }
  return out;
}
