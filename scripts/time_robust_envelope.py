"""Times ``f8stall.robust_envelope`` of the 3rd-order law over 100 plants on the
robustness ids (wall and CPU time), as docs/robustness.md quotes it.

    .venv/bin/python scripts/time_robust_envelope.py
"""

from __future__ import annotations

import time

import f8stall


def main() -> None:
    law = f8stall.GarrardJordanPolicy(3)
    for env_id in ("F8StallRobust-v0", "F8StallFault-v0"):
        wall, cpu = time.perf_counter(), time.process_time()
        r = f8stall.robust_envelope(law, env_id, plants=100, seed=0)
        print(
            f"{env_id}: {time.perf_counter() - wall:.2f} s wall, "
            f"{time.process_time() - cpu:.2f} s CPU; "
            f"median {r['median_deg']:.2f} deg, p5 {r['p5_deg']:.2f} deg"
        )


if __name__ == "__main__":
    main()
