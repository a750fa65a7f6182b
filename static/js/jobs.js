// Server jobs (a loop, a supply loop, a study) followed with their progress bar, and cancelled.
import * as api from "./api.js";
import { $ } from "./dom.js";

/** Follow a job until it ends: its progress bar `${prefix}-progress` and message `${prefix}-message`
 * every `interval` ms; a failure's reason into `errorBox`. The ended job. */
export async function followJob(job, path, prefix, errorBox, interval, percent = true) {
  $(`${prefix}-job`).hidden = false;
  while (job.status === "queued" || job.status === "running") {
    $(`${prefix}-progress`).value = job.progress;
    $(`${prefix}-message`).textContent = percent ? `${Math.round(100 * job.progress)} %: ${job.message}` : job.message;
    await new Promise((ok) => setTimeout(ok, interval));
    job = await api.get(`${path}/${job.id}`);
  }
  $(`${prefix}-progress`).value = job.progress;
  $(`${prefix}-message`).textContent = job.status === "done" ? "done" : `${job.status}: ${job.message}`;
  if (job.status === "failed") errorBox.textContent = job.error ? job.error.msg : job.message;
  return job;
}

/** Ask a running job to stop; its message says so. */
export async function cancelJob(path, id, prefix, errorBox) {
  if (!id) return;
  try { await api.del(`${path}/${id}`); $(`${prefix}-message`).textContent = "cancelling…"; }
  catch (err) { errorBox.textContent = err.message; }
}
