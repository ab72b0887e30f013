// The site page's robots and tasks cards: a heading with the count and a DataTable (filter,
// sort, pages) whose last column edits or deletes the row's robot or task (after a
// confirmation dialog; plans made before keep their own copy of the site).

import {del} from "../../api.js";
import {announce, h} from "../../dom.js";
import {DataTable} from "../../table.js";
import {confirmDialog} from "../dialog.js";

async function remove(page, kind, item, {text, label, query}) {
  const Kind = kind[0].toUpperCase() + kind.slice(1);
  if (!await confirmDialog(`Delete ${kind} ${item.name}?`, text, label)) return;
  try {
    await del(`${page.base}/${kind}s/${item.id}${query}`);
    announce(`${Kind} ${item.name} deleted`);
    await page.reload();
    document.getElementById(`${kind}s-title`).focus();
  } catch (error) {
    page.ctx.notice(`${Kind} ${item.name} could not be deleted: ${error.summary}`);
  }
}

/**
 * `kind` "robot" or "task"; `columns` of the DataTable (the actions column is added);
 * `items()` the current list; `onEdit(item)`; `deleting(item)` → `{text, label, query}` of its
 * confirmation and request. `update()` redraws from `items()`.
 */
export function entityCard(page, {kind, title, columns, items, onEdit, deleting}) {
  const onDelete = (item) => remove(page, kind, item, deleting(item));
  const titleId = `${kind}s-title`;
  const heading = h("h2", {id: titleId, tabindex: "-1"});
  const table = new DataTable({label: title, noun: `${kind}s`, empty: `No ${kind}s yet.`,
    rowAttrs: (item) => ({[`data-${kind}`]: item.name}),
    columns: [...columns, {key: "actions", label: "Actions", sort: false, className: "row-actions", cell: (item) => [
      h("button", {type: "button", class: "link", "aria-label": `Edit ${kind} ${item.name}`, onclick: () => onEdit(item)}, "Edit"),
      h("button", {type: "button", class: "link danger", "aria-label": `Delete ${kind} ${item.name}`,
        onclick: () => onDelete(item)}, "Delete")]}]});
  const element = h("section", {class: "card", "aria-labelledby": titleId}, heading, table.element);
  return {element, update: () => {
    heading.textContent = `${title} (${items().length})`;
    table.set(items());
  }};
}
