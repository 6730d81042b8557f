// The one place the page talks to the server: every REST call and the stream URL go through here,
// so the bearer token (issue 7) and the per-tab client id are added in exactly one spot.

const TOKEN_KEY = "wingbox.token";
const CLIENT_KEY = "wingbox.clientId";

function randomId() {
  if (crypto.randomUUID) return crypto.randomUUID();
  const b = crypto.getRandomValues(new Uint8Array(16));
  return Array.from(b, (x) => x.toString(16).padStart(2, "0")).join("");
}

// A token given as ?token= is kept for the tab (sessionStorage) and taken out of the address bar,
// so it is not left in the history or copied along with the URL.
function loadToken() {
  const url = new URL(location.href);
  const fromUrl = url.searchParams.get("token");
  if (fromUrl) {
    sessionStorage.setItem(TOKEN_KEY, fromUrl);
    url.searchParams.delete("token");
    history.replaceState(null, "", url.pathname + url.search + url.hash);
  }
  return sessionStorage.getItem(TOKEN_KEY);
}

// sessionStorage is per tab, so one id per tab; it survives a reload of the same tab.
function loadClientId() {
  let id = sessionStorage.getItem(CLIENT_KEY);
  if (!id) {
    id = randomId();
    sessionStorage.setItem(CLIENT_KEY, id);
  }
  return id;
}

const token = loadToken();
export const clientId = loadClientId();

export function authHeaders() {
  const h = { "X-Client-Id": clientId };
  if (token) h.Authorization = `Bearer ${token}`;
  return h;
}

/** An answer other than 2xx: status, the parsed body and the per-field messages found in it. */
export class ApiError extends Error {
  constructor(status, body, fieldErrors, message) {
    super(message);
    this.status = status;
    this.body = body;
    this.fieldErrors = fieldErrors; // [{field: "target_in[0]", message: "..."}]
  }
}

// Turn a pydantic/FastAPI location (["body", "target_in", 0]) or a dotted name into
// "target_in[0]", the form the server's own InvalidInput messages use.
function fieldName(loc) {
  if (typeof loc === "string") return loc;
  if (!Array.isArray(loc)) return "";
  const parts = loc.filter((p, i) => !(i === 0 && (p === "body" || p === "query" || p === "path")));
  let name = "";
  for (const p of parts) {
    if (typeof p === "number") name += `[${p}]`;
    else name += name ? `.${p}` : String(p);
  }
  return name;
}

/** Every error body shape the server may send, reduced to a list of {field, message}. */
export function parseErrors(body) {
  if (body == null) return [];
  if (typeof body === "string") return [{ field: "", message: body }];
  const out = [];
  const take = (item) => {
    if (item == null) return;
    if (typeof item === "string") { out.push({ field: "", message: item }); return; }
    const field = fieldName(item.field ?? item.loc ?? "");
    const message = item.message ?? item.msg ?? item.detail ?? JSON.stringify(item);
    out.push({ field, message: typeof message === "string" ? message : JSON.stringify(message) });
  };
  const list = body.errors ?? body.detail ?? body.error ?? body;
  if (Array.isArray(list)) list.forEach(take);
  else if (typeof list === "object" && (list.errors || list.detail)) return parseErrors(list);
  else take(list);
  return out;
}

export async function request(method, path, body) {
  const init = { method, headers: authHeaders() };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(path, init);
  } catch (e) {
    throw new ApiError(0, null, [], `The server did not answer (${e.message}).`);
  }
  const text = await res.text();
  let data = null;
  if (text) {
    try { data = JSON.parse(text); } catch { data = text; }
  }
  if (!res.ok) {
    if (res.status === 409) window.dispatchEvent(new Event("wingbox:conflict")); // maybe mastership
    const errors = parseErrors(data);
    const summary = errors.length
      ? errors.map((e) => (e.field ? `${e.field}: ${e.message}` : e.message)).join("; ")
      : `${res.status} ${res.statusText}`;
    throw new ApiError(res.status, data, errors, summary);
  }
  return data;
}

export const api = {
  get: (path) => request("GET", path),
  post: (path, body) => request("POST", path, body ?? {}),
  put: (path, body) => request("PUT", path, body),
  del: (path) => request("DELETE", path),
};

/** Fetch a file with the same headers and hand it to the browser as a download. */
export async function download(path, filename) {
  const res = await fetch(path, { headers: authHeaders() });
  if (!res.ok) throw new ApiError(res.status, null, [], `Download failed: ${res.status} ${res.statusText}`);
  const blob = await res.blob();
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}

/** The stream URL; a WebSocket cannot carry headers, so the token and client id ride in the query. */
export function streamUrl(hz) {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const q = new URLSearchParams({ hz: String(hz), client_id: clientId });
  if (token) q.set("token", token);
  return `${proto}//${location.host}/api/stream?${q}`;
}
