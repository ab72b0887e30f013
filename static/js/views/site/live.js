// The open site page follows changes made elsewhere (another tab, a colleague, a script).
//
// Every SITE_POLL_MS the page asks for the site and the number of plans. A new revision is
// drawn at once unless a form is open (then a notice offers to reload, and the form keeps
// what was typed); new plans, and listed ones still queued or running, are read again. The
// timer stops when the page is left.

import {announce} from "../../dom.js";
import {get} from "../../api.js";

export const SITE_POLL_MS = 4000;
const PLAN_FINAL = new Set(["succeeded", "failed", "cancelled"]);

export function watch(page) {
  const {ctx, base, state} = page;
  let timer = 0;
  let staleShown = 0;
  ctx.onCleanup(() => clearTimeout(timer));
  const tick = async () => {
    if (!ctx.alive()) return;
    const asked = Date.now();
    try {
      const [site, plans] = await Promise.all([get(`${base}?obstacles=cells`), get(`${base}/plans?limit=1`)]);
      if (!ctx.alive()) return;
      if ((state.loadedAt || 0) >= asked) {
        // this page reloaded itself (its own edit) while the answers were on their way: they are not news
      } else if (site.revision !== state.site.revision) {
        if (page.editor.isOpen) {
          if (staleShown !== site.revision) {
            staleShown = site.revision;
            ctx.notice(`This site was changed elsewhere (version ${site.revision}). Save or cancel the form to see the changes.`, "info");
          }
        } else {
          await page.reload();
          announce(`Site updated elsewhere: version ${site.revision}`);
        }
      } else if (plans.total !== state.plansTotal || state.plans.some((p) => !PLAN_FINAL.has(p.status))) {
        await page.reloadPlans();  // a new plan, or a listed one still queued or running
      }
    } catch (error) {
      // A deleted site or a revoked key: api.js has already shown it or signed out.
      if (error && error.status === 404) {
        ctx.notice("This site no longer exists (deleted elsewhere).");
        return;
      }
    }
    if (ctx.alive()) timer = setTimeout(tick, SITE_POLL_MS);
  };
  timer = setTimeout(tick, SITE_POLL_MS);
}
