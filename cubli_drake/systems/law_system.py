"""A law as one Drake LeafSystem: ``LawSystem(law)``.

It declares an input port per law input and an output port per law output (under the
law's port names), the law's state as one discrete state group, the periodic update at
the law's period and, for laws that have one, an initialization update.  It holds no
logic of its own: it is a board (``cubli_drake.systems.board``) of that one law, so the
per-law diagram and the board diagram run the same code.
"""

from .board import LawSystem  # noqa: F401
