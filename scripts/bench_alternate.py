"""Criterion bench binaries of two or more builds, alternated round by round.

The project's machine is shared, and its speed changes from one minute to the next,
so two builds are compared by running their benches in turn, several rounds, and
reading each build's minimum and median over the rounds:

    cargo bench -p f8-plant --bench env --no-run        # prints the binary's path
    cp target/release/deps/env-<hash> /tmp/env-this     # and the same from another build
    .venv/bin/python scripts/bench_alternate.py --rounds 6 \\
        --filter 'vector_env/step/(64|4096)$' /tmp/env-base /tmp/env-this
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

LINE = re.compile(r"test (\S+)\s+\.\.\. bench:\s+([\d,]+) ns/iter")


def run_once(binary: Path, bench_filter: str, seconds: float) -> dict[str, float]:
    """One run of a bench binary: each bench's point estimate, in ns."""
    args = [str(binary), "--bench", "--warm-up-time", "0.5"]
    args += ["--measurement-time", str(seconds), "--output-format", "bencher", bench_filter]
    out = subprocess.run(args, capture_output=True, text=True, check=True).stdout
    found = {m.group(1): float(m.group(2).replace(",", "")) for m in LINE.finditer(out)}
    if not found:
        sys.exit(f"{binary}: no bench matched {bench_filter!r}")
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("binaries", nargs="+", type=Path, help="criterion bench binaries")
    parser.add_argument("--filter", required=True, help="criterion's bench filter (a regex)")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=1.5, help="measurement time per bench")
    args = parser.parse_args()
    for b in args.binaries:
        if not b.is_file():
            parser.error(f"no bench binary at {b}")
    if args.rounds < 1:
        parser.error(f"--rounds {args.rounds}: at least 1")
    times: dict[tuple[str, Path], list[float]] = defaultdict(list)
    for r in range(args.rounds):
        for b in args.binaries:
            for name, ns in run_once(b, args.filter, args.seconds).items():
                times[name, b].append(ns)
        print(f"round {r + 1} of {args.rounds} done", file=sys.stderr)
    for name in sorted({name for name, _ in times}):
        print(name)
        for b in args.binaries:
            v = [t / 1e3 for t in times[name, b]]
            rounds = " ".join(f"{t:.2f}" for t in v)
            low, mid = min(v), statistics.median(v)
            print(f"  {b.name:24} min {low:9.2f} us  median {mid:9.2f} us  ({rounds})")


if __name__ == "__main__":
    main()
