"""Scenario configuration: the YAML schema and the validated scenario."""
