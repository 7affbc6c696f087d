"""Array type aliases shared by the package (one place, so signatures stay readable)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

NDArrayFloat = npt.NDArray[np.float64]
NDArrayInt = npt.NDArray[np.int64]
NDArrayBool = npt.NDArray[np.bool_]
ArrayLike = npt.ArrayLike
NDArrayAny = npt.NDArray[Any]
