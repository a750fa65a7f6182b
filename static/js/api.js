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

// A 503 (server busy with other fits or simulations) is retried after its Retry-After, three times.
async function withRetry(request) {
  for (let attempt = 0; ; attempt++) {
    const r = await request();
    if (r.status !== 503 || attempt >= 3) return r;
    const wait = Number(r.headers.get("retry-after") || 1);
    await new Promise((ok) => setTimeout(ok, wait * 1000));
  }
}

export async function post(path, body) {
  return handle(await withRetry(() => fetch(path, { method: "POST", headers: { "content-type": "application/json" },
                                                    body: JSON.stringify(body) })));
}
export async function postText(path, text, type = "text/csv") {
  return handle(await fetch(path, { method: "POST", headers: { "content-type": type }, body: text }));
}
export async function get(path) { return handle(await fetch(path)); }
export async function put(path, body) {
  return handle(await fetch(path, { method: "PUT", headers: { "content-type": "application/json" },
                                    body: JSON.stringify(body) }));
}
export async function del(path) {
  const r = await fetch(path, { method: "DELETE" });
  if (!r.ok && r.status !== 204) await handle(r);
}
