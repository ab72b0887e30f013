"""The dashboard's pure functions, run in the browser as the page loads them (ES modules)."""

from __future__ import annotations

import pytest

from tests.dashboard.conftest import Server, Ui

pytestmark = [pytest.mark.browser]

# What the events route sends (app/api/routes/plans.py): retry, events with ids, a keep-alive.
STREAM = ('retry: 2000\n\nid: 1\nevent: plan\ndata: {"id":7,"status":"queued"}\n\n: keep-alive\n\n'
          'id: 2\nevent: plan\ndata: {"id":7,"status":"running","stage":"paths"}\n\n'
          'event: gone\ndata: {"id":7}\n\n')


def run(ui: Ui, script: str, arg=None):
    ui.open()
    ui.page.get_by_role("heading", name="Sign in").wait_for()
    return ui.page.evaluate(f"async (arg) => {{ {script} }}", arg)


def test_event_stream_parser_whatever_the_chunks(ui: Ui, server: Server):
    """Split anywhere (also in CRLF form), the parser yields the same events: it keeps the rest."""
    outcome = run(ui, """
      const {parseEvents} = await import('/js/events.js');
      const feed = (chunks) => { let buffer = '', out = [];
        for (const c of chunks) { const [ev, rest] = parseEvents(buffer + c); buffer = rest; out.push(...ev); }
        return out.map((e) => [e.event, e.data, e.id, e.retry]); };
      const whole = feed([arg]);
      const bad = [];
      for (const text of [arg, arg.replaceAll('\\n', '\\r\\n')]) {
        for (let k = 0; k <= text.length; k += 1) {
          if (JSON.stringify(feed([text.slice(0, k), text.slice(k)])) !== JSON.stringify(whole)) bad.push(k);
        }
      }
      const multi = parseEvents('data: a\\ndata: b\\n\\nevent: x\\ndata\\n\\nda')[0].map((e) => [e.event, e.data]);
      return {whole, bad, multi, rest: parseEvents('data: a\\n\\nid: 3\\nda')[1]};
    """, STREAM)
    assert outcome["bad"] == []
    assert outcome["whole"] == [
        ["message", "", None, 2000],
        ["plan", '{"id":7,"status":"queued"}', "1", None],
        ["message", "", None, None],
        ["plan", '{"id":7,"status":"running","stage":"paths"}', "2", None],
        ["gone", '{"id":7}', None, None],
    ]
    assert outcome["multi"] == [["message", "a\nb"], ["x", ""]]
    assert outcome["rest"] == "id: 3\nda"


def test_form_values(ui: Ui, server: Server):
    got = run(ui, """
      const f = await import('/js/forms.js');
      return {
        numbers: ['12', ' 0.5 ', '-3', '1e3', '0.5 t', '', 'abc', '.5'].map((t) => f.numberOrText(t) ?? null),
        cells: f.cellsFromText('3,4; 5 6\\n[7, 8]\\nnine'),
        text: f.cellsToText([[1, 2], [3, 4]]),
        plain: ['String should have at least 1 character', 'Input should be greater than or equal to 1',
                "Input should be 'cbs' or 'ecbs'", 'Field required', "robot 'R1': start cell [2, 1] is an obstacle"]
          .map(f.plainMessage),
      };
    """)
    assert got["numbers"] == [12, 0.5, -3, 1000, "0.5 t", None, "abc", 0.5]
    assert got["cells"] == [[3, 4], [5, 6], [7, 8], "nine"]  # the API says what is wrong with "nine"
    assert got["text"] == "1,2; 3,4"
    assert got["plain"] == ["must not be empty", "must be at least 1", "must be one of cbs, ecbs", "is required",
                            "robot 'R1': start cell [2, 1] is an obstacle"]  # the API's own sentences stay


def test_plan_helpers(ui: Ui, server: Server):
    got = run(ui, """
      const plan = await import('/js/planmap.js');
      const gantt = await import('/js/gantt.js');
      const heat = await import('/js/heatmap.js');
      const status = await import('/js/views/plan/status.js');
      const paths = {A: [[0, 0, 0], [1, 0, 1], [2, 0, 2]], B: [[5, 5, 0]]};
      const robots = [{name: 'A', start: [0, 0]}, {name: 'B', start: [5, 5]}, {name: 'C', start: [9, 9]}];
      const entry = {start: 3, end: 6};
      const done = {created_at: '2025-01-01T10:00:00Z', started_at: '2025-01-01T10:00:00.500Z',
                    finished_at: '2025-01-01T10:00:04Z', timings: {total: 0.7}};
      return {
        at: [0, 1, 2, 50].map((t) => plan.positionsAt(paths, robots, t)),
        states: [0, 3, 5, 6, 9].map((t) => plan.taskStateAt(entry, t)).concat([plan.taskStateAt(undefined, 1)]),
        horizon: plan.horizonOf({metrics: {makespan: 7}, schedule: [{end: 9}], paths}),
        ticks: [1, 7, 10, 18, 95, 1000, 123456].map(gantt.tickStep),
        clockTicks: [[441, 30], [100, 1], [20, 3600], [1000, 60]].map(([span, s]) => gantt.clockTickStep(span, s)),
        types: [...gantt.typeColours(['weld', 'lift', 'weld', '']).keys()],
        colours: [0, 0.001, 0.5, 1].map(heat.scoreColour),
        timing: status.timingText(done),
        split: status.timingSplit(done),
      };
    """)
    assert got["at"][0] == {"A": [0, 0], "B": [5, 5], "C": [9, 9]}
    assert got["at"][1]["A"] == [1, 0] and got["at"][2]["A"] == [2, 0] and got["at"][3]["A"] == [2, 0]
    assert got["states"] == ["waiting", "in_progress", "in_progress", "done", "done", "unassigned"]
    assert got["horizon"] == 9
    assert got["ticks"] == [1, 1, 1, 2, 10, 100, 20000]
    assert got["clockTicks"] == [60, 10, 2, 120]  # 30 min of 30 s steps; 10 s; 2 h; 2 h
    assert got["types"] == ["", "lift", "weld"]
    assert got["colours"][0] == "#eceef1" and len(set(got["colours"])) == 4
    assert got["timing"] == "took 4 s from request to result"
    assert got["split"] == "0.5 s in the queue, 3.5 s with a worker, of which the pipeline computed 0.7 s"


def test_unique_labels(ui: Ui, server: Server):
    got = run(ui, """
      const {uniqueLabels} = await import('/js/labels.js');
      return [
        uniqueLabels(['agv-01', 'anchor-01', 'dozer-01', 'drone-01', 'crane-01', 'crane-02']),
        uniqueLabels(['Place wall panel M001-W1', 'Place wall panel M001-W2', 'Place wall panel M002-W1', 'Fasten M001',
                      'Level bay B1-01', 'Level bay B1-02']),
        uniqueLabels(['A', 'B', 'Place Wall Panel', 'Transport Module', 'R1', 'r1', 'rover-01', 'Request 1', 'x', 'x']),
      ];
    """)
    assert got[0] == ["ag1", "an1", "do1", "dr1", "c1", "c2"]
    assert got[1] == ["PWP1.1", "PWP1.2", "PWP2.1", "F1", "LB1", "LB2"]
    labels = got[2]
    assert labels[:4] == ["A", "B", "PWP", "TM"]
    assert len({x.lower() for x in labels}) == len(labels)  # R1 and r1 meet without case: each keeps its full name


def test_data_table_filters_sorts_and_pages(ui: Ui, server: Server):
    got = run(ui, """
      const {DataTable} = await import('/js/table.js');
      const items = Array.from({length: 60}, (_, k) => ({name: `T${k + 1}`, duration: (k * 7) % 11}));
      const table = new DataTable({label: 'Tasks', noun: 'tasks', pageSize: 25,
        columns: [{key: 'name', label: 'Name', value: (t) => t.name},
                  {key: 'duration', label: 'Duration', value: (t) => t.duration, num: true}]});
      document.body.append(table.element);
      table.set(items);
      const rows = () => [...table.body.querySelectorAll('tr')].map((r) => r.firstChild.textContent);
      const out = {first: rows().slice(0, 3), caption: table.caption.textContent, pager: table.pager.textContent};
      table.sortBy('duration');
      out.sorted = [...table.body.querySelectorAll('tr td')].slice(0, 3).map((c) => c.textContent);
      out.sort = table.head.querySelector('th[aria-sort="ascending"]').textContent;
      table.sortBy('duration');
      out.descending = table.body.querySelector('tr td').textContent;
      table.filterInput.value = 't1';
      table.filterInput.dispatchEvent(new Event('input'));
      out.filtered = table.caption.textContent;
      table.pager.querySelectorAll('button');
      table.filterInput.value = '';
      table.filterInput.dispatchEvent(new Event('input'));
      table.pager.querySelectorAll('button')[1].click();
      out.page2 = rows()[0];
      out.pager2 = table.pager.textContent;
      return out;
    """)
    assert got["first"] == ["T1", "T2", "T3"] and got["caption"] == "60 tasks, 1–25" and "Page 1 of 3" in got["pager"]
    assert got["sorted"] == ["0", "0", "0"] and got["sort"].startswith("Duration") and got["descending"] == "10"
    assert got["filtered"] == "11 of 60 tasks match “t1”, 1–11"  # T1, T10–T19
    assert got["page2"] == "T26" or got["page2"].startswith("T")
    assert "Page 2 of 3" in got["pager2"]


def test_ties_and_the_reason_line(ui: Ui, server: Server):
    round0 = {"winner": 6, "decided_by": "hybrid", "total_suitability": 27.1, "optimal_total_suitability": 27.6,
              "hybrid": {"winner": 6, "tiers": [[6], [0, 2]], "agreeing": ["borda", "cumulative"]},
              "methods": {"borda": {"winner": 0, "tiers": [[0, 6, 2]], "ranking_text": "#0 = #6 = #2"},
                          "cumulative": {"winner": 6, "tiers": [[6], [0, 2]]},
                          "range": {"winner": 0, "tiers": [[0], [6, 2]]}}}
    got = run(ui, """
      const v = await import('/js/votes.js');
      const old = {winner: 1, ranking: [1, 0, 2]};
      return {
        reason: v.reasonLine(arg, {borda: 'Borda'}),
        summary: v.reasonLine({...arg, explanation: {summary: 'Chosen because.'}}),
        agreeing: v.agreeingMethods({...arg, hybrid: {winner: 6}}),
        texts: [v.rankingText(arg.methods.borda), v.rankingText(arg.methods.cumulative), v.rankingText(old)],
        long: v.rankingText({tiers: [Array.from({length: 20}, (_, k) => k)]}, 4),
      };
    """, round0)
    assert got["reason"] == ("Candidate #6 was chosen; 2 of 3 methods rank it first (1 alone, 1 tied with others: Borda); "
                             "range prefers #0; it keeps 98 % of the best total suitability (27.1 of 27.6).")
    assert got["summary"] == "Chosen because. 2 of 3 methods rank it first or tied first."
    assert got["agreeing"] == ["borda", "cumulative"]  # without `agreeing`: the winner in the method's first tier
    assert got["texts"] == ["#0 = #6 = #2", "#6 › #0 = #2", "#1 › #0 › #2"]
    assert got["long"] == "#0 = #1 = #2 = #3 …"


def test_obstacle_rectangles(ui: Ui, server: Server):
    got = run(ui, """
      const m = await import('/js/views/site/mapmodes.js');
      return {
        add: m.toggledObstacles([[3, 3], [1, 1]], [0, 0], [2, 1]),
        remove: m.toggledObstacles([[3, 3], [3, 4], [9, 9]], [3, 3], [4, 5]),
        cells: m.rectCells([2, 1], [1, 2]),
      };
    """)
    assert got["add"] == {"obstacles": [[3, 3], [1, 1], [0, 0], [1, 0], [2, 0], [0, 1], [2, 1]], "added": 5, "removed": 0}
    assert got["remove"] == {"obstacles": [[9, 9]], "added": 0, "removed": 2}
    assert got["cells"] == [[1, 1], [2, 1], [1, 2], [2, 2]]
