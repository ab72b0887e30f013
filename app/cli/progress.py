"""Progress of long commands on stderr, shown only when stderr is a terminal.

One bar per command (rich): a count with the time left (``bench eval``: *37/52 plans · 0:00:41
left*) or a share done (``hvbta plan``: the pipeline's fraction and stage), with the current
item's text. It goes to stderr whatever ``--format`` or ``--out`` say, so a JSON answer on
stdout stays clean; when stderr is not a terminal (a pipe, a file, CI) nothing is shown.

    with Progress("plan", total=None) as bar:     # a share: bar.fraction(0.4, "paths round 2/5")
        ...
    with Progress("bench eval", total=52, unit="plans") as bar:
        bar.advance("100x200 seed 1: hybrid")     # one more done, and what runs next
"""

from __future__ import annotations

import sys
from types import TracebackType
from typing import IO, Any

FRACTION_STEPS = 1000


def stderr_is_terminal(stream: IO[str] | None = None) -> bool:
    stream = stream or sys.stderr
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # closed or not a real stream
        return False


class Progress:
    """A progress bar on ``stream`` (stderr) when it is a terminal (``enabled`` None), else silent."""

    def __init__(self, label: str, *, total: int | None, unit: str = "", stream: IO[str] | None = None,
                 enabled: bool | None = None):
        self.label, self.total, self.unit = label, total, unit
        self.stream = stream or sys.stderr
        self.enabled = stderr_is_terminal(self.stream) if enabled is None else enabled
        self._bar: Any = None
        self._task: Any = None

    def __enter__(self) -> Progress:
        if not self.enabled:
            return self
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            TaskProgressColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )
        from rich.progress import Progress as Bar

        count = self.total is not None
        columns = [TextColumn("[bold]{task.fields[label]}"), BarColumn(),
                   MofNCompleteColumn() if count else TaskProgressColumn(),
                   TextColumn(self.unit) if count and self.unit else TextColumn(""),
                   TimeElapsedColumn(), TextColumn("·"), TimeRemainingColumn(), TextColumn("left  {task.description}")]
        self._bar = Bar(*columns, console=Console(file=self.stream, force_terminal=True), transient=False,
                        refresh_per_second=8)
        self._bar.__enter__()
        self._task = self._bar.add_task("", total=self.total if count else FRACTION_STEPS, label=self.label)
        return self

    def advance(self, text: str = "", n: int = 1) -> None:
        """``n`` more items done; ``text`` says what runs now."""
        if self._bar is not None:
            self._bar.update(self._task, advance=n, description=text)

    def note(self, text: str) -> None:
        """Say what runs now, without counting anything done."""
        if self._bar is not None:
            self._bar.update(self._task, description=text)

    def fraction(self, share: float, text: str = "") -> None:
        """The share done (0 to 1) and what runs now."""
        if self._bar is not None:
            self._bar.update(self._task, completed=round(max(0.0, min(1.0, share)) * FRACTION_STEPS), description=text)

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None) -> None:
        if self._bar is not None:
            self._bar.__exit__(kind, error, tb)
            self._bar = None


def pipeline_text(event: dict[str, Any]) -> str:
    """What a pipeline progress event says: ``paths round 3/13 · 1,204 nodes`` (a schedule in rounds),
    ``paths step 140 · 23/60 tasks`` (a continuous one)."""
    text = event["stage"]
    if "round" in event and event.get("rounds"):
        text += f" round {event['round'] + 1}/{event['rounds']}"
    if event.get("tasks"):
        text += f" step {event.get('time', 0)} · {event.get('done', 0)}/{event['tasks']} tasks"
    search = event.get("search") or {}
    if search.get("nodes_expanded") is not None:
        text += f" · {search['nodes_expanded']:,} nodes"
    return text
