// A table of items with a filter, sortable columns and pages, all in the page (the items are loaded).
//
//   const table = new DataTable({label: "Robots", columns, pageSize: 25, rowAttrs: (r) => ({"data-robot": r.name})});
//   table.set(items);   // redraws; the filter, sort and page are kept (the page is clamped)
//
// A column: `{key, label, value: (item) => sortable value, cell: (item) => node or text,
// num: bool, sort: false}`. Sorting: click (or Enter on) a column header button; `aria-sort`
// says the order. The filter matches every column's text, case-insensitive. The caption says
// what is shown ("12 of 60 tasks match “weld”, 1–12").

import {h, newId, scroller} from "./dom.js";

export class DataTable {
  constructor({label, noun = "items", columns, pageSize = 25, rowAttrs = () => ({}), empty = "Nothing yet."}) {
    this.label = label;
    this.noun = noun;
    this.columns = columns;
    this.pageSize = pageSize;
    this.rowAttrs = rowAttrs;
    this.emptyText = empty;
    this.items = [];
    this.sortKey = null;
    this.sortDir = 1;
    this.page = 0;
    this.query = "";
    const id = newId("filter");
    this.filterInput = h("input", {type: "search", id, autocomplete: "off", placeholder: "name, type, status…",
      oninput: () => { this.query = this.filterInput.value.trim().toLowerCase(); this.page = 0; this.render(); }});
    this.caption = h("caption", {"aria-live": "polite"});
    this.head = h("thead");
    this.body = h("tbody");
    this.table = h("table", {class: "data"}, this.caption, this.head, this.body);
    this.pager = h("div", {class: "pager"});
    this.emptyNote = h("p", {class: "muted"}, empty);
    this.element = h("div", {class: "data-table"},
      h("div", {class: "table-tools"}, h("label", {for: id}, `Filter ${noun}`), this.filterInput),
      scroller(`${label} table`, this.table), this.pager, this.emptyNote);
    this.renderHead();
  }

  set(items) {
    this.items = items;
    this.render();
  }

  renderHead() {
    this.head.replaceChildren(h("tr", {}, this.columns.map((col) => {
      if (col.sort === false) return h("th", {scope: "col"}, col.label);
      const state = this.sortKey === col.key ? (this.sortDir > 0 ? "ascending" : "descending") : "none";
      const arrow = state === "ascending" ? " ▲" : state === "descending" ? " ▼" : "";
      return h("th", {scope: "col", "aria-sort": state},
        h("button", {type: "button", class: "sort", onclick: () => this.sortBy(col.key)}, col.label,
          h("span", {"aria-hidden": "true"}, arrow)));
    })));
  }

  sortBy(key) {
    this.sortDir = this.sortKey === key ? -this.sortDir : 1;
    this.sortKey = key;
    this.renderHead();
    this.render();
    const button = [...this.head.querySelectorAll("button.sort")].find((b, k) => this.sortable()[k].key === key);
    if (button) button.focus();
  }

  sortable() {
    return this.columns.filter((col) => col.sort !== false);
  }

  text(item) {
    return this.columns.map((col) => String(col.value ? col.value(item) ?? "" : "")).join(" ").toLowerCase();
  }

  /** The items shown by the filter, in the sort order. */
  shown() {
    let items = this.query ? this.items.filter((item) => this.text(item).includes(this.query)) : [...this.items];
    const col = this.columns.find((c) => c.key === this.sortKey);
    if (col && col.value) {
      const dir = this.sortDir;
      items = items.map((item, k) => [item, k]).sort(([a, i], [b, j]) => {
        const x = col.value(a);
        const y = col.value(b);
        const order = typeof x === "number" && typeof y === "number" ? x - y
          : String(x ?? "").localeCompare(String(y ?? ""), undefined, {numeric: true, sensitivity: "base"});
        return order * dir || i - j;
      }).map(([item]) => item);
    }
    return items;
  }

  render() {
    const items = this.shown();
    const pages = Math.max(1, Math.ceil(items.length / this.pageSize));
    this.page = Math.min(this.page, pages - 1);
    const from = this.page * this.pageSize;
    const rows = items.slice(from, from + this.pageSize);
    this.body.replaceChildren(...rows.map((item) => h("tr", this.rowAttrs(item), this.columns.map((col, k) => {
      const content = col.cell ? col.cell(item) : String(col.value(item) ?? "—");
      return k === 0 ? h("th", {scope: "row"}, content) : h("td", {class: col.num ? "num" : col.className || ""}, content);
    }))));
    const range = items.length ? `, ${from + 1}–${from + rows.length}` : "";
    this.caption.textContent = this.query
      ? `${items.length} of ${this.items.length} ${this.noun} match “${this.query}”${range}`
      : `${this.items.length} ${this.noun}${items.length > this.pageSize ? range : ""}`;
    this.table.hidden = !this.items.length;
    this.element.querySelector(".table-tools").hidden = !this.items.length;
    this.emptyNote.hidden = Boolean(this.items.length);
    this.pager.replaceChildren(...(pages > 1 ? [
      h("button", {type: "button", class: "secondary small", disabled: this.page === 0,
        onclick: () => { this.page -= 1; this.render(); }}, "Previous"),
      h("span", {class: "muted"}, `Page ${this.page + 1} of ${pages}`),
      h("button", {type: "button", class: "secondary small", disabled: this.page >= pages - 1,
        onclick: () => { this.page += 1; this.render(); }}, "Next"),
    ] : []));
  }
}
