"""Small helpers the scripts share: whole-or-nothing file writes (``f8stall._atomic``),
the repo's paths, the comparison's alpha0s (``f8stall.compare``)."""

from __future__ import annotations

from pathlib import Path

from f8stall._atomic import write_atomically, write_json_atomically, write_text_atomically
from f8stall.compare import COST_GRID_DEG, PAPER_ALPHA0_DEG

__all__ = [
    "COST_GRID_DEG",
    "PAPER_ALPHA0_DEG",
    "ROOT",
    "write_atomically",
    "write_json_atomically",
    "write_text_atomically",
]

ROOT = Path(__file__).resolve().parents[1]
