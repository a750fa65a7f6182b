// The three design stages recomputed together: at the start and after a change every stage depends on (the
// pressure unit, an opened design, the preset, a design of a Pareto front).
import { updateDetailed } from "./detailed.js";
import { updateIdentified } from "./identified.js";
import { updateRapid } from "./rapid.js";

export async function updateAll() {
  await Promise.all([updateRapid(), updateDetailed(), updateIdentified()]);
}
