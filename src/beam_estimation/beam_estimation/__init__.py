"""State and modal estimators for the cantilever beam."""
