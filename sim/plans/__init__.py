"""Bundled bay plans (TOML, `sim.bayplan`), written by ``tools/make_bay_plans.py``."""
