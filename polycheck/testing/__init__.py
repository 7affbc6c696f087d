"""Test oracles, adversarial scene families and audits of the collision kernel (like ``numpy.testing``).

Nothing here is used by :func:`polycheck.check`; tests, benchmarks and the certificate audit import it.
"""
