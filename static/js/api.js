// The REST API under /v1: requests with the user's key, problem+json errors.
//
// The key is remembered per browser (localStorage: every tab of this browser uses it, until
// "Sign out" forgets it; tabs follow a sign-in or sign-out made in another one) and is sent
// as `Authorization: Bearer <key>`. Every error answer of the API is an RFC 9457 problem
// document (`title`, `detail`, `errors: [{field, message}]`); it becomes an ApiError.

export const API = "/v1";
export const KEY = "hvbta.apiKey";

export function getKey() {
  return localStorage.getItem(KEY) || "";
}

export function setKey(key) {
  if (key) localStorage.setItem(KEY, key);
  else localStorage.removeItem(KEY);
}

/** An error answer of the API (or no answer: `status` 0). */
export class ApiError extends Error {
  constructor(status, problem) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.name = "ApiError";
    this.status = status;
    this.problem = problem;
    this.errors = Array.isArray(problem.errors) ? problem.errors : [];
  }

  /** One line for a notice: the title and the detail. */
  get summary() {
    const {title, detail} = this.problem;
    if (title && detail && detail !== title) return `${title}: ${detail}`;
    return title || detail || `HTTP ${this.status}`;
  }
}

export function authHeaders() {
  const key = getKey();
  return key ? {Authorization: `Bearer ${key}`} : {};
}

/**
 * `request("POST", "/sites", {body})`: the answer's JSON (or text, or null for 204).
 * Throws ApiError for an error answer; a 401 also fires `hvbta:unauthorized` on window.
 */
export async function request(method, path, {body, text = false, signal, headers = {}} = {}) {
  const init = {method, signal, headers: {Accept: "application/json, application/problem+json", ...authHeaders(), ...headers}};
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(API + path, init);
  } catch (error) {
    if (error.name === "AbortError") throw error;
    throw new ApiError(0, {title: "The server cannot be reached", detail: String(error.message || error)});
  }
  if (!response.ok) throw await errorOf(response);
  if (response.status === 204) return null;
  if (text) return response.text();
  return response.json();
}

/** The ApiError of an error `response` (reads its problem document). */
export async function errorOf(response) {
  let problem;
  try {
    problem = await response.json();
  } catch {
    problem = {title: response.statusText || `HTTP ${response.status}`, status: response.status};
  }
  const error = new ApiError(response.status, problem);
  if (response.status === 401) window.dispatchEvent(new CustomEvent("hvbta:unauthorized", {detail: error}));
  return error;
}

export const get = (path, options) => request("GET", path, options);
export const post = (path, body, options = {}) => request("POST", path, {...options, body});
export const patch = (path, body, options = {}) => request("PATCH", path, {...options, body});
export const del = (path, options) => request("DELETE", path, options);

let choicesAsked = null;
/** The API's closed sets (`GET /v1/dashboard/choices`: methods, planners, statuses), asked once per page load. */
export function choices() {
  if (!choicesAsked) choicesAsked = get("/dashboard/choices").catch((error) => { choicesAsked = null; throw error; });
  return choicesAsked;
}

/** Every item of a paged list (`{data, total, limit, offset}`), `limit` per request. */
export async function all(path, {limit = 1000, signal} = {}) {
  const items = [];
  const sep = path.includes("?") ? "&" : "?";
  for (;;) {
    const page = await get(`${path}${sep}limit=${limit}&offset=${items.length}`, {signal});
    items.push(...page.data);
    if (!page.data.length || items.length >= page.total) return items;
  }
}
