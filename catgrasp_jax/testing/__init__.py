"""Fixtures the tests, benchmarks and notebooks share: synthetic Eq. 2 scenes with known optima
(``synthetic``) and probe grasp poses, good and bad, on an object (``probes``)."""
