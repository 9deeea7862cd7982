"""Shared test settings: a Hypothesis profile with sensible example counts and no deadlines
(numba compiles on first call, which would trip a per-example deadline)."""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "omniloc",
    max_examples=int(os.environ.get("OMNILOC_HYPOTHESIS_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("omniloc")
