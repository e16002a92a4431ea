"""C++ twins of cubli-drake's Python blocks, built from Drake primitives.

Each twin reads the configuration of the Python LeafSystem it replaces (constructed and
validated as usual, not added to the diagram) and computes the same update as symbolic
expressions evaluated by Drake's C++ systems (``block.BlockBuilder``): no Python runs
during the simulation for that block.  ``build_scenario_diagram(cpp_blocks=True)`` (the
default) uses them for an IMU error model serving one IMU, the wheel encoders, the
parallel PID, the jump supervisor and the brake; ``tests/test_compiled.py`` checks each
against its Python original.  Where a twin measured no faster, the block stays Python:
an error model of six IMUs (numpy's vector operations are as cheap) and the estimators
(a compiled AHRS cost twice the Python one per tick; docs/performance.md).
"""
