"""Helpers shared by the workspace tests (importable as ``helpers``)."""
