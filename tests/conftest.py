"""Suite-wide settings: hypothesis fit for a loaded 2-core CI machine."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

# Timing is not what these properties test: under load (CI beside other builds) input
# generation and examples run slowly, which must not fail a test. Every other health
# check stays on. HYPOTHESIS_PROFILE=default gives hypothesis's own settings back.
# derandomize: CI sees the same examples every run, so a property either holds or is a
# reproducible failure, never one run in N (set HYPOTHESIS_PROFILE=explore to search anew).
settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.register_profile("explore", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
