"""Hypothesis profiles (tests/test_grid_properties.py): "quick" in make test, "thorough" in make test-all, both
derandomized so that CI sees the same examples every run; "explore" draws new ones."""

from hypothesis import HealthCheck, settings

_COMMON = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
           "print_blob": True}
settings.register_profile("quick", max_examples=60, derandomize=True, **_COMMON)
settings.register_profile("thorough", max_examples=300, derandomize=True, **_COMMON)
settings.register_profile("explore", max_examples=300, **_COMMON)
settings.load_profile("quick")
