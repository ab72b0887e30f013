// #/ — the caller's sites: list, create (form), upload (scenario document or MovingAI .map), delete.
//
// The list is `GET /v1/dashboard/sites`: per site its grid, numbers of obstacles, robots and
// tasks, the latest plan (status, link) and the owner (the name of the key that made it),
// a page of 50 at a time.

import {del, get, post} from "../api.js";
import {announce, h, scroller, when} from "../dom.js";
import {FieldErrors, cellsFromText, field, input, numberOrText} from "../forms.js";
import {confirmDialog} from "./dialog.js";

const PAGE = 50;

// A scenario document from a file: JSON, or YAML (.yaml/.yml, as `hvbta scenario generate
// --out site.yaml` writes). YAML is read with js-yaml's core schema (YAML 1.2: no dates, no
// custom tags), loaded only when a YAML file is chosen. Throws an Error naming the file.
export async function parseScenario(fileName, text) {
  if (/\.ya?ml$/i.test(fileName)) {
    const {load, CORE_SCHEMA} = await import("../vendor/js-yaml.js");
    try {
      return load(text, {schema: CORE_SCHEMA, filename: fileName});
    } catch (error) {
      throw new Error(`${fileName} is not YAML: ${error.reason || error.message}${error.mark ? ` (line ${error.mark.line + 1}, column ${error.mark.column + 1})` : ""}`);
    }
  }
  try {
    return JSON.parse(text);
  } catch (error) {
    throw new Error(`${fileName} is not JSON: ${error.message}`);
  }
}

function siteRow(site, onDelete) {
  const last = site.last_plan;
  return h("tr", {"data-site": site.id},
    h("th", {scope: "row"}, h("a", {href: `#/sites/${site.id}`}, site.name)),
    h("td", {}, `${site.width} × ${site.height}`),
    h("td", {class: "num"}, String(site.robots)),
    h("td", {class: "num"}, String(site.tasks)),
    h("td", {class: "num"}, String(site.obstacles)),
    h("td", {}, last ? [h("a", {href: `#/plans/${last.id}`}, `Plan ${last.id}`), " ",
      h("span", {class: `badge status-${last.status}`}, last.status), h("span", {class: "muted"}, ` ${when(last.finished_at || last.created_at)}`)]
      : h("span", {class: "muted"}, "none yet")),
    h("td", {}, site.owner || "—"),
    h("td", {}, when(site.updated_at)),
    h("td", {}, h("button", {type: "button", class: "link danger", "aria-label": `Delete site ${site.name}`,
      onclick: () => onDelete(site)}, "Delete")));
}

function createForm(ctx) {
  const name = input({name: "name", required: true});
  const width = input({name: "width", inputmode: "numeric", value: "10"});
  const height = input({name: "height", inputmode: "numeric", value: "10"});
  const cellSize = input({name: "cell_size_m", inputmode: "decimal", value: "1"});
  const obstacles = h("textarea", {name: "obstacles", rows: "2", placeholder: "5,5; 5,6"});
  const description = h("textarea", {name: "description", rows: "2"});
  const fields = {
    name: field("Name", name), width: field("Width (cells)", width), height: field("Height (cells)", height),
    cell_size_m: field("Cell size (m)", cellSize),
    obstacles: field("Obstacle cells", obstacles, {hint: "x,y pairs separated by ; or new lines. You can also draw them on the map later.", wide: true}),
    description: field("Description", description, {hint: "Construction context (weather, phase…); the LLM reads it.", wide: true}),
  };
  const form = h("form", {class: "card", "aria-labelledby": "new-site-title", novalidate: true});
  const errors = new FieldErrors(form);
  for (const [path, f] of Object.entries(fields)) errors.bind(path, f.wrap, f.control);
  form.append(h("h2", {id: "new-site-title"}, "New site"),
    h("div", {class: "grid-fields"}, Object.values(fields).map((f) => f.wrap)),
    h("button", {type: "submit"}, "Create site"));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    errors.clear();
    const body = {name: name.value, width: numberOrText(width.value) ?? null, height: numberOrText(height.value) ?? null,
      obstacles: cellsFromText(obstacles.value), cell_size_m: numberOrText(cellSize.value) ?? 1, description: description.value};
    try {
      const site = await post("/sites", body);
      announce(`Site ${site.name} created`);
      ctx.navigate(`#/sites/${site.id}`);
    } catch (error) {
      errors.show(error);
    }
  });
  return form;
}

function uploadForm(ctx) {
  const file = h("input", {type: "file", name: "file", accept: ".json,.yaml,.yml,.map,application/json,application/yaml,text/plain", required: true});
  const name = input({name: "name", placeholder: "from the file name"});
  const fileField = field("Scenario document (.json, .yaml) or MovingAI map (.map)", file,
    {hint: "A scenario document (site, attributes, robots, tasks — e.g. the paper's Table I) makes the whole site; a .map makes an empty site of that grid.", wide: true});
  const nameField = field("Site name for a .map", name);
  const form = h("form", {class: "card", "aria-labelledby": "upload-title", novalidate: true});
  const errors = new FieldErrors(form);
  errors.bind("file", fileField.wrap, file).bind("name", nameField.wrap, name);
  // Everything inside an imported document (site.name, robots[1].start…) is about the file.
  errors.resolve((path) => (path === "name" ? null : {container: fileField.wrap, control: file}));
  form.append(h("h2", {id: "upload-title"}, "Upload a site"), fileField.wrap, nameField.wrap,
    h("button", {type: "submit"}, "Upload"));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    errors.clear();
    const chosen = file.files[0];
    if (!chosen) {
      errors.show({errors: [{field: "file", message: "choose a file first"}]});
      return;
    }
    const text = await chosen.text();
    const base = chosen.name.replace(/\.[^.]+$/, "");
    try {
      let site;
      if (/\.map$/i.test(chosen.name) || /^type\s+octile/i.test(text)) {
        site = await post("/sites", {name: name.value.trim() || base, map: text});
      } else {
        let scenario;
        try {
          scenario = await parseScenario(chosen.name, text);
        } catch (error) {
          errors.show({errors: [{field: "file", message: error.message}]});
          return;
        }
        site = await post("/sites/import", scenario);
      }
      announce(`Site ${site.name} created`);
      ctx.navigate(`#/sites/${site.id}`);
    } catch (error) {
      errors.show(error);
    }
  });
  return form;
}

export async function renderSites(container, ctx) {
  let offset = 0;
  const body = h("tbody");
  const status = h("p", {class: "muted", "aria-live": "polite"});
  const more = h("div", {class: "pager"});
  const columns = ["Name", "Grid", "Robots", "Tasks", "Obstacles", "Latest plan", "Owner", "Changed", "Actions"];
  const table = h("table", {class: "data sites"},
    h("caption", {class: "visually-hidden"}, "Your sites"),
    h("thead", {}, h("tr", {}, columns.map((c) => h("th", {scope: "col"}, c)))),
    body);

  async function remove(site) {
    const ok = await confirmDialog(`Delete site “${site.name}”?`, "Its robots, tasks and plans are deleted with it.", "Delete site");
    if (!ok) return;
    try {
      await del(`/sites/${site.id}`);
      announce(`Site ${site.name} deleted`);
      await load(offset);
      container.querySelector("h1").focus();
    } catch (error) {
      ctx.notice(`Site ${site.name} could not be deleted: ${error.summary}`);
    }
  }

  async function load(from) {
    const page = await get(`/dashboard/sites?limit=${PAGE}&offset=${from}`);
    if (!ctx.alive()) return;
    offset = from;
    body.replaceChildren(...page.data.map((site) => siteRow(site, remove)));
    status.textContent = page.total === 0
      ? "No sites yet: create one below, or upload a scenario document."
      : `${page.total} site${page.total === 1 ? "" : "s"}${page.total > PAGE ? `, showing ${from + 1}–${from + page.data.length}` : ""}.`;
    table.hidden = page.total === 0;
    more.replaceChildren(...[
      from > 0 && h("button", {type: "button", class: "secondary small", onclick: () => load(Math.max(0, from - PAGE))}, "Previous"),
      from + page.data.length < page.total && h("button", {type: "button", class: "secondary small", onclick: () => load(from + PAGE)}, "Next"),
    ].filter(Boolean));
  }

  await load(0);
  if (!ctx.alive()) return;
  container.replaceChildren(
    h("h1", {tabindex: "-1"}, "Sites"),
    h("section", {"aria-label": "Site list"}, status, scroller("Sites table", table), more),
    h("div", {class: "two-up"}, createForm(ctx), uploadForm(ctx)));
}
