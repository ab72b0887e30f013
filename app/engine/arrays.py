"""The array types of the engine's annotations.

``FloatArray`` for scores, ratings and times, ``IntArray`` for indices and counts, ``BoolArray``
for masks. Shapes are in the docstrings; numpy's annotations do not carry them.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
IntArray: TypeAlias = npt.NDArray[np.int64]
BoolArray: TypeAlias = npt.NDArray[np.bool_]
