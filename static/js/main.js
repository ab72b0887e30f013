// The dashboard: the API key, the header, and a hash router over the views.
//
//   #/            sites (list, create, upload, delete)
//   #/sites/ID    one site: the map editor, robots, tasks, plans
//   #/plans/ID    one plan: live status, heatmap, votes, assignment, Gantt chart, replay, re-plan
//
// The key is remembered by this browser (localStorage, api.js) until "Sign out": every tab
// uses it, and a sign-in or sign-out in one tab is followed by the others (the storage
// event). `GET /v1/health` says whether the API needs one (`auth`); `GET /v1/keys/me`
// checks it and gives the name and role shown in the header.

import {KEY, get, getKey, setKey} from "./api.js";
import {announce, clear, h} from "./dom.js";
import {field, input} from "./forms.js";
import {renderPlan} from "./views/plan.js";
import {renderSite} from "./views/site.js";
import {renderSites} from "./views/sites.js";

const ROUTES = [
  [/^#?\/?$/, renderSites, "Sites"],
  [/^#\/sites\/(\d+)$/, renderSite, "Site"],
  [/^#\/plans\/(\d+)$/, renderPlan, "Plan"],
];

const state = {auth: "on", caller: null, message: "", refused: false, navigation: 0, cleanups: []};

function main() {
  return document.getElementById("main");
}

export function notice(text, kind = "error") {
  const box = document.getElementById("notice");
  box.className = `notice ${kind}`;
  box.replaceChildren(h("p", {}, text), h("button", {type: "button", class: "link small", onclick: hideNotice}, "Dismiss"));
  box.hidden = false;
}

function hideNotice() {
  const box = document.getElementById("notice");
  box.hidden = true;
  box.replaceChildren();
}

function renderSession() {
  const box = document.getElementById("session");
  const caller = state.caller;
  if (!caller) {
    box.replaceChildren(h("p", {class: "muted"}, "Not signed in"));
    return;
  }
  const who = state.auth === "off"
    ? [h("span", {}, "No key needed (HVBTA_AUTH=off) "), h("span", {class: `role role-${caller.role}`}, caller.role)]
    : [h("span", {class: "visually-hidden"}, "Signed in as "), h("strong", {class: "who"}, caller.name), " ",
      h("span", {class: `role role-${caller.role}`, title: "role of this key"}, caller.role)];
  const parts = [h("p", {class: "who-line", "data-testid": "caller"}, who)];
  if (state.auth !== "off") {
    parts.push(h("button", {type: "button", class: "secondary small", title: "Forget the key in this browser (every tab)",
      onclick: () => signOut("You are signed out: this browser no longer keeps the key.")}, "Sign out"));
  }
  box.replaceChildren(...parts);
}

function signOut(message, refused = false) {
  setKey("");
  state.caller = null;
  state.message = message;
  state.refused = refused;
  renderSession();
  route();
}

async function identify() {
  try {
    state.caller = await get("/keys/me");
    state.message = "";
  } catch (error) {
    state.caller = null;
    state.refused = true;
    if (error.status === 401) {
      setKey("");
      state.message = `The API refused the key: ${error.problem.detail || error.summary}`;
    } else {
      state.message = `The key could not be checked: ${error.summary}`;
    }
  }
}

function renderSignIn(container) {
  const key = input({type: "password", name: "key", autocomplete: "off", spellcheck: "false", required: true});
  const keyField = field("API key", key, {hint: "Create one with: hvbta keys create --name me --role manager. "
    + "This browser remembers it (every tab) until you sign out."});
  const refused = Boolean(state.message) && state.refused;
  const message = h("p", {class: refused ? "field-error" : "muted", id: "key-error", hidden: !state.message}, state.message);
  if (refused) {
    key.setAttribute("aria-invalid", "true");
    key.setAttribute("aria-describedby", `${key.getAttribute("aria-describedby")} key-error`);
  }
  const form = h("form", {class: "card narrow", onsubmit: async (event) => {
    event.preventDefault();
    setKey(key.value.trim());
    await identify();
    renderSession();
    if (state.caller) {
      announce(`Signed in as ${state.caller.name}, ${state.caller.role}`);
      route();
    } else {
      renderSignIn(container);
    }
  }}, keyField.wrap, message, h("button", {type: "submit"}, "Use this key"));
  clear(container).append(
    h("h1", {tabindex: "-1"}, "Sign in"),
    h("p", {}, "This HVBTA service needs an API key for everything but its health check."),
    form);
  document.title = "Sign in · HVBTA";
  // On the first page load focus stays at the top (the skip link comes first); later, the
  // key field gets it after a refusal, the heading after signing out.
  if (refused) key.focus();
  else if (state.navigation > 1) container.querySelector("h1").focus();
}

function renderNotFound(container, hash) {
  clear(container).append(h("h1", {tabindex: "-1"}, "Page not found"),
    h("p", {}, `Nothing is at ${hash}. `, h("a", {href: "#/"}, "Back to the sites")));
}

/** Context handed to a view: its parameters, the caller, and hooks bound to this navigation. */
function context(navigation, params) {
  return {
    params,
    caller: state.caller,
    alive: () => navigation === state.navigation,
    onCleanup: (fn) => state.cleanups.push(fn),
    notice,
    navigate: (hash) => { window.location.hash = hash; },
  };
}

async function route() {
  state.navigation += 1;
  const navigation = state.navigation;
  for (const fn of state.cleanups.splice(0)) {
    try { fn(); } catch (error) { console.warn("cleanup failed", error); }
  }
  hideNotice();
  const container = main();
  if (!state.caller) {
    renderSignIn(container);
    return;
  }
  const hash = window.location.hash || "#/";
  for (const [pattern, view, title] of ROUTES) {
    const match = hash.match(pattern);
    if (!match) continue;
    clear(container).append(h("p", {class: "muted loading"}, "Loading…"));
    document.title = `${title} · HVBTA`;
    const ctx = context(navigation, match.slice(1).map(Number));
    try {
      await view(container, ctx);
    } catch (error) {
      if (!ctx.alive()) return;
      if (error.status === 401) return; // handled by hvbta:unauthorized
      clear(container).append(errorView(error));
    }
    if (ctx.alive() && navigation > 1) {
      // After a navigation inside the page, focus goes to the new page's heading (as a page
      // load would start reading there); on the first load it stays at the top.
      const heading = container.querySelector("h1");
      if (heading && !container.contains(document.activeElement)) heading.focus();
    }
    return;
  }
  renderNotFound(container, hash);
}

/** A page for an error that stopped a view: 404 says what is missing. */
export function errorView(error) {
  const status = error.status;
  const title = status === 404 ? "Not found" : status === 0 ? "The server cannot be reached" : "Something went wrong";
  const detail = status === 404
    ? `${error.problem.detail || "It does not exist"}. It may have been deleted, or it belongs to another manager's key.`
    : error.summary || String(error);
  return h("section", {class: "error-page"}, h("h1", {tabindex: "-1"}, title), h("p", {}, detail),
    h("p", {}, h("a", {href: "#/"}, "Back to the sites")));
}

window.addEventListener("hvbta:unauthorized", (event) => {
  if (!state.caller) return;
  signOut(`The API refused the key: ${event.detail.problem.detail || event.detail.summary}`, true);
});

window.addEventListener("hashchange", () => route());

// Another tab of this browser signed in or out: follow it.
window.addEventListener("storage", async (event) => {
  if (event.key !== KEY && event.key !== null) return;
  if (!getKey()) {
    if (state.caller && state.auth !== "off") signOut("You were signed out in another tab.");
    return;
  }
  await identify();
  renderSession();
  route();
});

// The skip link must not change the hash (the router owns it): it only moves focus.
document.querySelector(".skip-link").addEventListener("click", (event) => {
  event.preventDefault();
  main().focus();
});

async function boot() {
  try {
    const health = await get("/health");
    state.auth = health.auth || "on";
  } catch (error) {
    document.getElementById("session").replaceChildren();
    clear(main()).append(h("h1", {tabindex: "-1"}, "The API is not available"), h("p", {}, error.summary || String(error)));
    return;
  }
  if (state.auth === "off" || getKey()) await identify();
  renderSession();
  route();
}

boot();
