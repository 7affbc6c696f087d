"""numba kernels. Each takes only C-contiguous float64 / int64 arrays; callers validate and convert first.

Nothing outside :mod:`polycheck` calls these directly: the public wrappers live beside the concepts
(``PolyTrajectory``, ``check``) and own the boundary checks.
"""
