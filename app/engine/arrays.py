"""The array types of the engine's annotations.

``FloatArray`` for scores, ratings and times, ``IntArray`` for indices and counts, ``BoolArray``
for masks, ``AnyFloatArray`` where either float precision comes. Shapes are in the docstrings:
numpy's annotations do not carry them.
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
IntArray: TypeAlias = npt.NDArray[np.int64]
BoolArray: TypeAlias = npt.NDArray[np.bool_]
AnyFloatArray: TypeAlias = npt.NDArray[np.floating[Any]]
"""float32 or float64: the requirement kinds' fits and margins keep their inputs' precision."""
