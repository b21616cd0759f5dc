"""Where a figure or a file came from: the commit, the software versions, the hardware."""

from __future__ import annotations

import functools
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

CODE_PATHS = (":/idrl", ":/cli", ":/bench", ":/pyproject.toml")  # from the top of the checkout


@functools.cache
def git_commit() -> str | None:
    """The commit of the idrl checkout in use, with ``-dirty`` if its code differs from it (the
    library, the command line, the benchmarks, pyproject.toml; run folders, results and docs that
    change as runs go do not count).

    Call it when a run starts. It is read once per process: a long-lived process (a sweep's worker)
    keeps running the code it imported first, even when HEAD moves on under it (a sweep's worker
    imports every trainer at its first cell, `sweep._pin_code`, so that holds for all its cells).
    """
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0 or not head.stdout.strip():
        return None
    return head.stdout.strip() + ("-dirty" if status.stdout.strip() else "")


def software_versions() -> dict[str, str]:
    """Versions that decide whether a result or a dataset repeats bit for bit."""
    import gymnasium as gym
    import h5py
    import minari
    import mujoco
    import numpy as np
    import torch

    import idrl

    return {
        "idrl": idrl.__version__,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "mujoco": mujoco.__version__,
        "minari": minari.__version__,
        "h5py": h5py.__version__,
        "torch": torch.__version__,
    }


def hardware() -> dict[str, object]:
    """The machine a figure was measured on. `torch_cpu` is the instruction set torch's CPU kernels
    dispatch to (AVX2, AVX512, ...): a matrix product rounds differently on another one, so a
    network policy's actions, and the episodes a chaotic task grows from them, can differ across
    CPUs on the same software."""
    import torch

    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_gib": round(memory, 1),
        "platform": platform.platform(),
        "torch_cpu": torch.backends.cpu.get_cpu_capability(),
    }


def bench_record(name: str, commit: str | None, torch_threads: int) -> dict[str, object]:
    """The provenance a benchmark's result file starts with (take `commit` when the run starts)."""
    return {
        "benchmark": name,
        "command": "python " + " ".join(shlex.quote(a) for a in sys.argv),
        "git_commit": commit,
        "hardware": hardware(),
        "load_average_at_end": os.getloadavg(),
        "software": software_versions(),
        "torch_threads": torch_threads,
    }


def bench_header(title: str, result: dict[str, object]) -> list[str]:
    """The first lines of every benchmark's Markdown summary: what wrote it, from which command and
    commit, on which machine and under what load."""
    hw = result["hardware"]
    script = str(result["command"]).split()[1] if len(str(result["command"]).split()) > 1 else "?"
    load = result.get("load_average_at_end")
    loaded = (
        f"; load average at the end {load[0]:.2f} (other runs may have shared the machine)" if load else ""
    )
    return [
        f"# {title}",
        "",
        f"Written by `{script}` from `{result['command']}` at commit `{result['git_commit']}`.",
        f"Hardware: {hw['cpu']}, {hw['cores']} cores, {hw.get('memory_gib', '?')} GiB; torch threads "
        f"{result['torch_threads']}{loaded}.",
    ]
