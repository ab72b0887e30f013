"""Plans over time: which robot does which task when, and the paths between.

Two schedules, one choice per plan (``PlanOptions.schedule``):

* **continuous** (default): every robot has its own timeline; a task starts as soon as its
  robot is on the task's cell and every task it depends on has ended; no global barrier.
  Candidate schedules come from well-known rules (:mod:`.dispatch`), are improved by a local
  search (:mod:`.search`), and the voting stage chooses one (:mod:`.decision`); the paths
  follow each robot's goal sequence (:mod:`app.engine.mapf.lifelong`).
* **rounds** (the paper's): assignment in synchronous rounds, one MAPF instance per round,
  joined in time (:mod:`.rounds`).

Modules: :mod:`.problem` (the scheduling instance), :mod:`.timing` (the times of a schedule
without collisions), :mod:`.dispatch` (the generators and the list-scheduling baseline),
:mod:`.search` (local search), :mod:`.metrics` (lower bound, per-robot figures),
:mod:`.decision` (candidates, ballots, the vote, the explanation), :mod:`.rounds`.
"""
