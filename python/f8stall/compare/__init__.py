"""The comparison's library: every controller through the stall-recovery protocol.

One module per concern, called in order by ``scripts/report.py``:

- ``controllers``: the controllers compared (classical laws, SB3 agents, the adaptive
  critic, the optimal open loop), each with what the table needs about it;
- ``flying``: flying a controller through the protocol (metrics, time histories,
  envelopes);
- ``optimum``: the optimal control's JSON, and J* at any alpha0;
- ``tables``: the table rows and their markdown and CSV forms;
- ``figures``: the matplotlib figures (matplotlib imported only there, when drawing).

Nothing here is imported by ``import f8stall``; stable-baselines3, torch and matplotlib
are imported only by the functions that need them.
"""

from __future__ import annotations

__all__ = ["COST_GRID_DEG", "ENV_ID", "PAPER_ALPHA0_DEG"]

ENV_ID = "F8Stall-v0"
PAPER_ALPHA0_DEG = (25.69, 25.99, 27.0, 30.0, 35.0)
# The report's cost-versus-alpha0 curve: every 2.5 deg from 10 deg (with the table's).
COST_GRID_DEG = (10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0, 32.5, 35.0, 37.5)
