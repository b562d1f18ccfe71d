"""Simulated piezo-actuated cantilever beam: physical models and the plant node."""
