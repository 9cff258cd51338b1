"""Small helpers the scripts share: whole-or-nothing file writes (``f8stall._atomic``),
the repo's paths."""

from __future__ import annotations

from pathlib import Path

from f8stall._atomic import write_atomically, write_json_atomically, write_text_atomically

__all__ = [
    "COST_GRID_DEG",
    "PAPER_ALPHA0_DEG",
    "ROOT",
    "write_atomically",
    "write_json_atomically",
    "write_text_atomically",
]

ROOT = Path(__file__).resolve().parents[1]
PAPER_ALPHA0_DEG = (25.69, 25.99, 27.0, 30.0, 35.0)
# The report's cost-versus-alpha0 curve: every 2.5 deg from 10 deg (with the table's).
COST_GRID_DEG = (10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0, 32.5, 35.0, 37.5)
