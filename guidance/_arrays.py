"""Array type aliases, so that every signature in ``guidance`` says what it takes."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["FloatArray"]

FloatArray = NDArray[np.float64]
