"""One line that names the machine a benchmark ran on (for docs/BENCHMARKS.md)."""

from __future__ import annotations

import os
import platform
import subprocess

import numpy as np


def machine(*extras: str) -> str:
    """CPU model (from ``lscpu``), core count, Python and numpy versions, then ``extras``."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        model = next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name"))
    except (OSError, subprocess.CalledProcessError, StopIteration):
        model = platform.processor() or platform.machine()
    parts = [model, f"{os.cpu_count()} cores", f"Python {platform.python_version()}", f"numpy {np.__version__}",
             *extras]
    return ", ".join(parts)
