"""The machine a measurement ran on, as result files and benchmark reports name it."""
from __future__ import annotations

import platform
from pathlib import Path

SIMD_LEVELS = ("avx512f", "avx2", "avx", "sse4_2")
"""Vector instruction sets, widest first: the widest a CPU has is named beside its model (the math
libraries pick their kernels, and so their rounding, by it)."""


def describe_cpu(cpuinfo: str) -> str:
    """The first processor of a ``/proc/cpuinfo`` text as ``<model name> (family F, model M, <widest SIMD>)``.

    The model name alone does not tell machine types apart: two AMD EPYC machines, both named
    ``AMD EPYC``, trained different policies from one trial key (walker-dir M-R Finetune seed 0,
    PER 117.5 on one and 108.1 on the other, family 25 model 17 with AVX-512). The family, the model
    number and the widest vector instruction set do. Fields the text lacks are left out."""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            if fields:
                break  # the first processor's block ends
            continue
        key, _, value = line.partition(":")
        fields.setdefault(key.strip().lower(), value.strip())
    name = fields.get("model name", "")
    flags = set(fields.get("flags", "").split())
    parts = [f"family {fields['cpu family']}"] if "cpu family" in fields else []
    parts += [f"model {fields['model']}"] if "model" in fields else []
    parts += [next(level for level in SIMD_LEVELS if level in flags)] if flags & set(SIMD_LEVELS) else []
    return f"{name} ({', '.join(parts)})" if name and parts else name


def cpu_model() -> str:
    """This machine's CPU (:func:`describe_cpu` of Linux ``/proc/cpuinfo``, else ``platform.processor()``): a
    trial's numbers depend on it, since CPUs that round float operations differently train different
    policies, and every timing does."""
    try:
        described = describe_cpu(Path("/proc/cpuinfo").read_text())
        if described:
            return described
    except OSError:
        pass
    return platform.processor() or platform.machine()


__all__ = ["SIMD_LEVELS", "cpu_model", "describe_cpu"]
