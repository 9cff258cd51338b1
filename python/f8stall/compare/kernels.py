"""Which CPU kernels torch trains with: pinned to AVX2, so that a seed's agent does not
depend on which x86-64 CPU trained it.

torch picks its ATen kernels by the CPU's instruction set (AVX-512 where it has it) and
MKL, which does torch's matrix products on x86-64, does the same; the kernels of each set
sum in another order, so the same seed gives other weights on an AVX-512 Xeon than on an
AVX2 EPYC, and a million steps turn that into another agent (docs/reproducing.md).
``ATEN_CPU_CAPABILITY=avx2`` and ``MKL_CBWR=AVX2`` (MKL's conditional numerical
reproducibility) fix both at AVX2 on every CPU that has it. On a CPU whose best is AVX2
they change nothing: a quick PPO run gives the same weights with and without them.

The variables act only in a process that has not yet loaded torch's kernels, so the
training entry points (``training.run_all``, ``training.train_one``, the tuning's
executor) set them before any worker starts or torch is imported. A value the user set
is kept: ``ATEN_CPU_CAPABILITY=default`` (or ``avx512``) in the environment wins.
"""

from __future__ import annotations

import os
import platform
from collections.abc import MutableMapping
from pathlib import Path

__all__ = ["PINNED", "cpu_has_avx2", "in_force", "pin_cpu_kernels", "start_ray"]

# The variables and their values on a CPU with AVX2.
PINNED = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2"}


def cpu_has_avx2(cpuinfo: Path | str = "/proc/cpuinfo") -> bool:
    """Whether this x86-64 CPU has AVX2 (from ``cpuinfo``'s flags; False elsewhere, or
    where the file cannot be read: the variables are then left alone)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return False
    for line in text.splitlines():
        if line.startswith("flags"):
            return "avx2" in line.split(":", 1)[-1].split()
    return False


def pin_cpu_kernels(
    environ: MutableMapping[str, str] | None = None, has_avx2: bool | None = None
) -> dict[str, str]:
    """Set ``PINNED`` in ``environ`` (``os.environ``) where the CPU has AVX2, keeping any
    value already set; returns the variables as they now stand (empty without AVX2)."""
    env = os.environ if environ is None else environ
    if not (cpu_has_avx2() if has_avx2 is None else has_avx2):
        return {}
    for name, value in PINNED.items():
        env.setdefault(name, value)
    return {name: env[name] for name in PINNED}


def start_ray(address: str, workers: int) -> None:
    """``ray.init`` with its workers on the pinned kernels: a local Ray of ``workers``
    CPUs for ``"local"``, else the cluster at ``address``."""
    import ray

    runtime_env = {"env_vars": pin_cpu_kernels()}
    if address == "local":
        ray.init(num_cpus=workers, include_dashboard=False, runtime_env=runtime_env)
    else:
        ray.init(address=address, runtime_env=runtime_env)


def in_force() -> dict[str, str]:
    """What this process trains with, for a run's record: torch's kernels as it reports
    them, and the variables as set (``""`` where unset)."""
    import torch

    return {
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        **{name.lower(): os.environ.get(name, "") for name in PINNED},
    }
