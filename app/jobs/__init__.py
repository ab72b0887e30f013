"""Plans as durable background jobs. The plan row in the database is the truth;
the queue (huey on SQLite by default, on Redis at scale) carries plan ids only.

=================  ========================================================================
module             what it holds
=================  ========================================================================
``queue``          huey from Settings, the ``plan`` task, tuned consumer polling
``submit``         a request → the plan row (snapshot, options with defaults) → the queue
``lease``          the row's state machine: claim, heartbeat, finish, hand back, cancel
``job``            the plan job: run the pipeline on the snapshot, heartbeat and progress
``recovery``       sweeps: plans whose worker died, queued plans missing from the queue
``worker``         one worker process: huey's consumer, sweeps, signals, health file
``supervisor``     child processes of ``hvbta serve``/``demo``/``worker --concurrency``
``problems``       the ``error`` of a failed plan as a problem document
``healthcheck``    ``python -m app.jobs.healthcheck`` for Docker
=================  ========================================================================

See ``docs/jobs.md``. Nothing is imported here, so ``import app.jobs.healthcheck`` stays light.
"""
