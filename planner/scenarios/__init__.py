"""Scenario files that ship with ssvplan (``ssvplan scenarios`` lists them)."""
