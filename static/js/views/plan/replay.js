// The plan page's 3D views: the embedded replay, and a link that opens the live viewer signed in.
//
// *Show the replay* fetches `GET /v1/plans/ID/replay.html` with the key and shows it in an
// `<iframe srcdoc>` with `sandbox="allow-scripts"` (no `allow-same-origin`: the replay's
// scripts run in an opaque origin and cannot read this page's storage, where the key is).
// *Open in the 3D viewer* asks `POST /v1/viewer/token` for a link (valid a few minutes)
// and opens it in a new tab: the viewer then shows this key's sites only.

import {post, request} from "../../api.js";
import {announce, h} from "../../dom.js";
import {section} from "./sections.js";

export function replaySection(planId) {
  const holder = h("div", {class: "replay-holder"});
  const button = h("button", {type: "button", class: "secondary"}, "Show the replay");
  const viewer = h("button", {type: "button", class: "secondary"}, "Open in the 3D viewer");
  const viewerNote = h("p", {class: "muted", "aria-live": "polite"});
  const note = h("p", {class: "muted"}, "An animated 3D replay of the paths (about 1 MB; its time bar counts plan steps), "
    + "or the live 3D viewer with every plan of your sites.");
  button.addEventListener("click", async () => {
    button.disabled = true;
    button.textContent = "Loading the replay…";
    try {
      const html = await request("GET", `/plans/${planId}/replay.html`, {text: true, headers: {Accept: "text/html"}});
      const frame = h("iframe", {class: "replay", title: `Replay of plan ${planId}`, sandbox: "allow-scripts"});
      frame.srcdoc = html;
      holder.replaceChildren(frame);
      button.remove();
      announce("The replay is shown");
    } catch (error) {
      button.disabled = false;
      button.textContent = "Show the replay";
      holder.replaceChildren(h("p", {class: "field-error"}, `The replay could not be loaded: ${error.summary || error}`));
    }
  });
  viewer.addEventListener("click", async () => {
    viewerNote.textContent = "";
    try {
      const link = await post("/viewer/token", undefined);
      if (!link.url) {
        viewerNote.textContent = "The viewer's address is not known to the API (set HVBTA_VIEWER_URL).";
        return;
      }
      viewer.dataset.href = link.url;
      const anchor = h("a", {href: link.url, target: "_blank", rel: "noopener", hidden: true});
      document.body.append(anchor);
      anchor.click();
      anchor.remove();
      viewerNote.textContent = "The viewer opens in a new tab.";
    } catch (error) {
      if (error.status !== 401) viewerNote.textContent = `The viewer link could not be made: ${error.summary || error}`;
    }
  });
  return section("3D replay and viewer", note, h("div", {class: "actions"}, button, viewer), viewerNote, holder);
}
