"""Experiments, every one a Scenario built by ``cubli_drake.scenario.builder.build`` and run
by ``cubli_drake.scenario.run``: the jump-up threshold sweep (``sweep``), the drop test
(``drop``), paper 001's edge-to-corner move (``edge_to_corner``) and the attitude estimators
scored against the plant (``estimator_study``)."""
