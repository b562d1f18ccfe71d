"""Scenarios, the scenario runner, the null controller and the bag recorder."""
