"""The machine a benchmark ran on: cores, memory, the CPU's model and the ISA flags that tell the
CPU kinds apart (their stage times do not compare)."""

from __future__ import annotations

import os
import platform
from pathlib import Path

import psutil

def cpu_model_name() -> str:
    """The CPU's model name (``lscpu``'s "Model name", from /proc/cpuinfo), or the platform's word."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# The flags of /proc/cpuinfo that tell the CPU kinds of the committed runs apart: AVX2 only, AVX-512
# with native bf16 (AVX512-BF16) and AMX; "amx" is any of the amx_* flags (tile, bf16, int8).
ISA_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx")


def isa_flags(cpuinfo: str | None = None) -> dict[str, bool]:
    """Whether the CPU has each of :data:`ISA_FLAGS`, from ``/proc/cpuinfo``'s first ``flags`` line
    (all false where there is none: not Linux, or not x86)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    line = next((line for line in cpuinfo.splitlines() if line.startswith("flags")), "")
    flags = set(line.split(":", 1)[1].split()) if ":" in line else set()
    return {name: any(flag.startswith("amx_") for flag in flags) if name == "amx" else name in flags
            for name in ISA_FLAGS}


def machine() -> dict[str, object]:
    info: dict[str, object] = {
        "cpu_cores": os.cpu_count(), "cpu": platform.processor() or platform.machine(),
        "memory_gib": round(psutil.virtual_memory().total / 2**30, 1), "python": platform.python_version(),
        "cpu_model": cpu_model_name(), "isa_flags": isa_flags(),
    }
    try:
        import torch

        from dtla.config import resolve_bf16_autocast

        # Whether this CPU computes bf16 natively (AMX or AVX512-BF16): stage times on such a CPU
        # and on an AVX2-only one are not comparable.
        info["cpu_bf16_native"] = resolve_bf16_autocast("auto", "cpu")
        if torch.cuda.is_available():
            info["gpu"] = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    return info
