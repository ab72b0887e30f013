"""LLM reasoning through litellm, behind the engine's two hooks.

The engine defines the interfaces (:class:`~app.engine.pipeline.LLMStage`,
:class:`~app.engine.assignment.Adjudicator`) and never imports this package; the callers
(``hvbta plan``, the worker's plan job, the benchmarks) build the hooks here and pass them to
:func:`~app.engine.pipeline.run_plan`.

=================  ========================================================================
module             what it holds
=================  ========================================================================
``config``         :class:`~app.llm.config.LLMConfig`: the model, its API, one plan's limits
``prompts``        the versioned prompt templates and the JSON documents they carry
``parse``          strict parsing of scoring and adjudication replies
``cache``          the answer-cache interface, an in-memory cache, the content key
``retry``          the retry backoff and ``Retry-After`` (seconds or an HTTP date)
``client``         litellm (imported lazily, offline) and the client: budget, retries, usage
``stage``          :func:`~app.llm.stage.make_hooks`: the scoring stage and the adjudicator
``database``       the ``llm_answers`` table as the answer cache
``setup``          :func:`~app.llm.setup.llm_hooks`: the hooks from Settings (the one entry point)
=================  ========================================================================

See ``docs/llm.md``. Nothing is imported here; litellm is imported on first use only.
"""
