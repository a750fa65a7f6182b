// Thin fetch wrapper: JSON in, JSON out; a 4xx/5xx becomes an ApiError carrying the server's details.
export class ApiError extends Error {
  constructor(status, detail) {
    const list = Array.isArray(detail) ? detail : [{ loc: [], msg: String(detail) }];
    super(list.map((d) => d.msg).join("; "));
    this.status = status;
    this.detail = list;
  }
}

async function handle(r) {
  const type = r.headers.get("content-type") || "";
  const body = type.includes("application/json") ? await r.json() : await r.text();
  if (!r.ok) throw new ApiError(r.status, body && body.detail !== undefined ? body.detail : body);
  return body;
}

// The API token (a server with BIFAC3_AUTH=token): asked once, on the first 401, and kept for the
// browser tab's session only (sessionStorage: gone when the tab closes, never in the URL).
const TOKEN_KEY = "bifac3-token";
let asking = null;

export function authHeaders() {
  const t = sessionStorage.getItem(TOKEN_KEY);
  return t ? { authorization: `Bearer ${t}` } : {};
}

async function askToken(reason) {
  if (!asking) {
    asking = Promise.resolve().then(() => {
      const t = window.prompt(`This server needs your API token (from \`bifac3 users add\`). ${reason}`);
      if (t && t.trim()) sessionStorage.setItem(TOKEN_KEY, t.trim());
      return Boolean(t && t.trim());
    }).finally(() => { setTimeout(() => { asking = null; }, 0); });
  }
  return asking;
}

// A 503 (server busy with other fits or simulations) is retried after its Retry-After, three times;
// a 401 asks for the token once and tries again.
async function withRetry(request) {
  for (let attempt = 0, asked = false; ; attempt++) {
    const r = await request();
    if (r.status === 401 && !asked) {
      asked = true;
      let why = "";
      try { why = (await r.clone().json()).detail[0].msg; } catch { /* not JSON */ }
      if (await askToken(why)) { attempt--; continue; }
      return r;
    }
    if (r.status !== 503 || attempt >= 3) return r;
    const wait = Number(r.headers.get("retry-after") || 1);
    await new Promise((ok) => setTimeout(ok, wait * 1000));
  }
}

/** fetch with the token and the retries; the raw Response (downloads, HTML). */
export function raw(path, init = {}) {
  return withRetry(() => fetch(path, { ...init, headers: { ...(init.headers || {}), ...authHeaders() } }));
}

export async function post(path, body) {
  return handle(await raw(path, { method: "POST", headers: { "content-type": "application/json" },
                                  body: JSON.stringify(body) }));
}
export async function postText(path, text, type = "text/csv") {
  return handle(await raw(path, { method: "POST", headers: { "content-type": type }, body: text }));
}
export async function get(path) { return handle(await raw(path)); }
/** Every row of a paginated list: page after page, by the X-Next-Cursor each full page gives. */
export async function getAll(path) {
  const rows = [];
  let cursor = null;
  for (;;) {
    const sep = path.includes("?") ? "&" : "?";
    const r = await raw(`${path}${sep}limit=500${cursor ? `&cursor=${encodeURIComponent(cursor)}` : ""}`);
    rows.push(...await handle(r));
    cursor = r.headers.get("x-next-cursor");
    if (!cursor) return rows;
  }
}
export async function put(path, body) {
  return handle(await raw(path, { method: "PUT", headers: { "content-type": "application/json" },
                                  body: JSON.stringify(body) }));
}
export async function del(path) {
  const r = await raw(path, { method: "DELETE" });
  if (!r.ok && r.status !== 204) await handle(r);
}
