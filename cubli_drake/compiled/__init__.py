"""C++ twins of cubli-drake's Python blocks, built from Drake primitives.

Each twin reads the configuration of the Python LeafSystem it replaces (constructed and
validated as usual, not added to the diagram) and computes the same update as symbolic
expressions evaluated by Drake's C++ systems (``block.BlockBuilder``): no Python runs
during the simulation for that block.  ``build_scenario_diagram(cpp_blocks=True)`` (the
default) uses them for the IMU error models, the wheel encoders, the parallel PID, the
jump supervisor and the brake; ``tests/test_compiled.py`` checks each against its Python
original.  Estimators stay Python: a compiled AHRS measured slower per tick than the
Python one (docs/performance.md).
"""
