// The votes of a plan, ties shown as ties (docs/assignment.md, "Voting").
//
// Per round: the chosen candidate and a one-line reason (the round's
// `explanation.summary` when the plan result has it, else built from the hybrid's
// figures), who decided, the hybrid's agreement — a method *agrees* when the chosen
// candidate is in its first tier, alone or tied (`hybrid.agreeing`) — Kendall's W and the
// margin; each method's first tier (`#0 = #1 = #2`: candidates it cannot separate), whether
// it agrees, the chosen candidate's score, its whole ranking (`ranking_text`: `=` for ties,
// `›` for preference) and its own figures; the candidates with who proposed them.

import {h, num, percent, scroller} from "./dom.js";
import {select} from "./forms.js";

/** A method's tiers (from `tiers`, or one candidate per tier from an older `ranking`). */
export function tiersOf(result) {
  if (Array.isArray(result.tiers) && result.tiers.length) return result.tiers;
  return (result.ranking || (result.winner !== undefined ? [result.winner] : [])).map((c) => [c]);
}

export function tierText(tier) {
  return tier.map((c) => `#${c}`).join(" = ");
}

/** A ranking as text: `ranking_text` when given, else built from the tiers (at most `max` candidates). */
export function rankingText(result, max = 12) {
  const text = result.ranking_text || tiersOf(result).map(tierText).join(" › ");
  const ids = (text.match(/#\d+/g) || []).length;
  if (ids <= max) return text;
  let seen = 0;
  let cut = 0;
  for (const match of text.matchAll(/#\d+/g)) {
    seen += 1;
    if (seen === max) { cut = match.index + match[0].length; break; }
  }
  return `${text.slice(0, cut)} …`;
}

/** The methods that rank `winner` first or tied first (`hybrid.agreeing` when the result has it). */
export function agreeingMethods(round) {
  const hybrid = round.hybrid || {};
  if (Array.isArray(hybrid.agreeing)) return hybrid.agreeing;
  const winner = hybrid.winner ?? round.winner;
  return Object.entries(round.methods || {}).filter(([, r]) => (tiersOf(r)[0] || []).includes(winner)).map(([name]) => name);
}

/** The round's one-line reason: `explanation.summary`, else built from the hybrid's figures. */
export function reasonLine(round, labels = {}) {
  const methods = Object.entries(round.methods || {});
  if (round.explanation && round.explanation.summary) {  // the engine's own words, and how the methods agreed
    const agreeing = agreeingMethods(round).length;
    return methods.length ? `${round.explanation.summary} ${agreeing} of ${methods.length} methods rank it first or tied first.`
      : round.explanation.summary;
  }
  const winner = round.winner;
  const name = (m) => labels[m] || m.replace(/_/g, " ");
  const parts = [`Candidate #${winner} was chosen`];
  if (round.decided_by === "adjudicator" && round.hybrid && round.hybrid.adjudication) {
    parts[0] += ` by the LLM adjudicator between ${(round.hybrid.adjudication.candidates || []).map((c) => `#${c}`).join(" and ")}`;
  }
  if (methods.length) {
    const agreeing = new Set(agreeingMethods(round));
    const tied = methods.filter(([m, r]) => agreeing.has(m) && (tiersOf(r)[0] || []).length > 1).map(([m]) => name(m));
    const alone = methods.filter(([m, r]) => agreeing.has(m) && (tiersOf(r)[0] || []).length === 1).length;
    let text = `${agreeing.size} of ${methods.length} methods rank it first`;
    if (tied.length) text += ` (${alone} alone, ${tied.length} tied with others: ${tied.join(", ")})`;
    parts.push(text);
    const others = methods.filter(([m]) => !agreeing.has(m)).map(([m, r]) => `${name(m)} prefers ${tierText(tiersOf(r)[0] || [])}`);
    if (others.length) parts.push(others.join("; "));
    const hybridTier = tiersOf(round.hybrid || {})[0] || [];
    if (hybridTier.length > 1) parts.push(`the hybrid ties it with ${hybridTier.filter((c) => c !== winner).map((c) => `#${c}`).join(", ")} and takes the higher total suitability`);
  }
  if (round.optimal_total_suitability) {
    parts.push(`it keeps ${percent(round.total_suitability / round.optimal_total_suitability)} of the best total suitability `
      + `(${num(round.total_suitability, 3)} of ${num(round.optimal_total_suitability, 3)})`);
  }
  return `${parts.join("; ")}.`;
}

function pairsText(pairs) {
  if (!pairs || !pairs.length) return "nobody assigned";
  return pairs.map((p) => (Array.isArray(p) ? `${p[0]} → ${p[1]}` : `${p.robot} → ${p.task}`)).join(", ");
}

function methodDetail(result, position) {
  const extra = [];
  if (result.threshold !== undefined) extra.push(`threshold ≥ ${result.threshold}`);
  if (result.median_grades) extra.push(`median grade ${result.median_grades[position] ?? "—"}`);
  if (result.budget !== undefined) extra.push(`budget ${result.budget}`);
  if (result.condorcet_winner !== undefined) extra.push(result.condorcet_winner === null ? "no Condorcet winner (Copeland)" : "Condorcet winner");
  return extra.join(" · ");
}

function roundView(round, labels) {
  const hybrid = round.hybrid || {};
  const methods = Object.entries(round.methods || {});
  const winner = round.winner;
  const candidates = round.candidates || [];
  // Scores are listed in the order of `candidates`; tiers, rankings and winners name candidate ids.
  const position = (id) => {
    const k = candidates.findIndex((c) => c.id === id);
    return k < 0 ? id : k;
  };
  const agreeing = new Set(agreeingMethods(round));
  const parts = [h("p", {class: "reason", "data-testid": "vote-reason"}, h("strong", {}, "Why: "), reasonLine(round, labels))];
  const facts = [
    ["Chosen candidate", winner === undefined ? "—" : `#${winner}`],
    ["Decided by", round.decided_by || "—"],
  ];
  if (hybrid.winner !== undefined) {
    const share = methods.length ? agreeing.size / methods.length : hybrid.agreement;
    facts.push(["Hybrid agreement", `${percent(share)} (${agreeing.size} of ${methods.length} methods rank it first or tied first)`],
      ["Hybrid ranking", rankingText(hybrid)], ["Kendall's W", num(hybrid.kendall_w, 3)], ["Margin", num(hybrid.margin, 3)]);
  }
  facts.push(["Total suitability", `${num(round.total_suitability, 4)} of an optimum ${num(round.optimal_total_suitability, 4)}`]);
  parts.push(h("dl", {class: "facts"}, facts.map(([k, v]) => h("div", {}, h("dt", {}, k), h("dd", {}, v)))));
  if (hybrid.adjudication) {
    const a = hybrid.adjudication;
    parts.push(h("p", {class: "adjudication"}, h("strong", {}, "Adjudication: "),
      a.error ? `failed (${a.error}); the hybrid's winner stands` : `the LLM chose #${a.choice} between ${(a.candidates || []).map((c) => `#${c}`).join(" and ")}: ${a.rationale || ""}`));
  }
  if (methods.length) {
    parts.push(scroller("Voting methods table", h("table", {class: "data methods"},
      h("caption", {}, "Each method's first tier (candidates it cannot separate are tied: =)"),
      h("thead", {}, h("tr", {}, ["Method", "First", "Agrees with the choice", "Score of the choice", "Ranking (best first)", "Notes"]
        .map((c) => h("th", {scope: "col"}, c)))),
      h("tbody", {}, methods.map(([name, r]) => {
        const first = tiersOf(r)[0] || [];
        const agrees = agreeing.has(name);
        return h("tr", {"data-method": name, class: agrees ? "agrees" : "differs"},
          h("th", {scope: "row"}, labels[name] || name.replace(/_/g, " ")),
          h("td", {}, tierText(first), first.length > 1 ? h("span", {class: "badge tie"}, `${first.length}-way tie`) : ""),
          h("td", {}, agrees ? (first.length > 1 ? "yes (tied first)" : "yes") : "no"),
          h("td", {class: "num"}, num((r.scores || [])[position(winner)], 4)),
          h("td", {class: "ranking"}, rankingText(r)),
          h("td", {}, methodDetail(r, position(winner))));
      })))));
  }
  if (candidates.length) {
    parts.push(scroller("Candidates table", h("table", {class: "data candidates"},
      h("caption", {}, "Candidate assignments offered to the vote"),
      h("thead", {}, h("tr", {}, ["#", "Proposed by", "Total suitability", "Quality", "Worst pair", "Travel", "Pairs"]
        .map((c) => h("th", {scope: "col"}, c)))),
      h("tbody", {}, candidates.map((c) => h("tr", {class: c.id === winner ? "chosen" : ""},
        h("th", {scope: "row"}, `#${c.id}`, c.id === winner ? h("span", {class: "badge status-succeeded"}, "chosen") : ""),
        h("td", {}, (c.generators || []).join(", ")),
        h("td", {class: "num"}, num(c.total_suitability, 4)),
        h("td", {class: "num"}, percent(c.quality)),
        h("td", {class: "num"}, num(c.min_suitability, 4)),
        h("td", {class: "num"}, num(c.travel, 1)),
        h("td", {}, pairsText(c.pairs))))))));
  }
  return parts;
}

/** The votes section's content for the plan result's `votes`; `labels`: method value → label (the API's choices). */
export function votesView(votes, labels = {}) {
  const rounds = votes.rounds && votes.rounds.length ? votes.rounds : [votes];
  const body = h("div", {class: "round-body"});
  const show = (k) => body.replaceChildren(...roundView(rounds[k], labels));
  const parts = [h("p", {}, `Method: ${labels[votes.method] || votes.method}. `,
    votes.method === "hybrid" ? "The hybrid ranks the candidates by a Borda count over the six methods' rankings; a method "
      + "agrees with it when the chosen candidate is in the method's first tier, alone or tied." : "")];
  if (rounds.length > 1) {
    const picker = select(rounds.map((r, k) => [String(k), `Round ${r.round ?? k} — ${(r.pairs || []).length} pairs`]), "0", {id: "round-picker"});
    picker.addEventListener("change", () => show(Number(picker.value)));
    parts.push(h("div", {class: "field inline"}, h("label", {for: "round-picker"}, `Round (of ${rounds.length})`), picker));
  }
  parts.push(body);
  show(0);
  return parts;
}
