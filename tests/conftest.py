"""Suite-wide settings: hypothesis fit for a loaded 2-core CI machine."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

# Timing is not what these properties test: under load (CI beside other builds) input
# generation and examples run slowly, which must not fail a test. Every other health
# check stays on. HYPOTHESIS_PROFILE=default gives hypothesis's own settings back.
settings.register_profile(
    "ci",
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
