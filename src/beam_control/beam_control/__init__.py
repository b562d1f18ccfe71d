"""Vibration controllers for the piezo-actuated cantilever beam."""
