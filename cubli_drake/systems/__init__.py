"""Thin Drake adapters over the laws: a LeafSystem per law (``LawSystem``), a controller
board per rate (``Board``), both built from one ``Wiring``."""

from .board import Board, BoardError  # noqa: F401
from .law_system import LawSystem  # noqa: F401
from .wiring import FORMS, Block, Wiring, WiringError, build_wiring  # noqa: F401
