"""polycheck: collision checking on continuous-time polynomial trajectory predictions."""

from __future__ import annotations

__version__ = "0.1.0"

from polycheck.errors import DataError

__all__ = ["DataError", "__version__"]
