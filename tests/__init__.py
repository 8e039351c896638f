"""The test suite; it mirrors the packages (tests/companion, tests/sitl_sim, tests/etgoa/...); helpers in tests/support."""
