"""Types of the compiled search (``_sipp.c``; see ``sipp.py``)."""

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

def search(neighbors: list[Sequence[int]], starts: dict[int, list[int]], ends: dict[int, list[int]],
           agents: dict[int, list[int]], keys: list[int], start: int, t0: int, goal: int, h: npt.NDArray[np.int32],
           ready: int, k0: int, deadline: float | None, clock: Callable[[], float],
           cancel: Callable[[], bool] | None) -> tuple[list[int] | None, int, int]: ...
