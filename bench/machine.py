"""The machine and versions a benchmark ran on, printed beside its figures."""

from __future__ import annotations

import os
import platform
import sys


def cpu_model() -> str:
    """The CPU model name (from /proc/cpuinfo where available)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def describe() -> str:
    """One line: CPU, cores, Python, NumPy, Gymnasium, DEAP versions."""
    import deap
    import gymnasium
    import numpy

    return (
        f"{cpu_model()}, {os.cpu_count()} cores; Python {platform.python_version()}, "
        f"NumPy {numpy.__version__}, Gymnasium {gymnasium.__version__}, DEAP {deap.__version__}"
    )


def command() -> str:
    """The command line that ran this script."""
    return "python " + " ".join(sys.argv)
