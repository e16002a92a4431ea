"""Scenarios: the typed schema, the one builder, the one run function, the score."""
