"""The machine a benchmark or results run was made on, for its report (one definition).

Benchmark scripts run as ``python benchmarks/x.py`` import it as ``machine``;
scripts/make_results.py (with the repository root on its path) as ``benchmarks.machine``.
"""

from __future__ import annotations

import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU model name (/proc/cpuinfo on Linux, else platform.processor())."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
