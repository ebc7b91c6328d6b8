"""Which dtype the networks' matmuls run in: ``algo.precision = auto | fp32 | bf16``.

bf16 pays only where the CPU multiplies bf16 in hardware: Intel's AMX tiles (``amx_bf16``,
Sapphire Rapids and later) run this project's matmuls 2-5x faster than fp32. Everywhere else
torch emulates bf16, and the same matmuls run 50-80x *slower* (measured on an AVX2-only AMD EPYC
with torch 2.13: 256 x 626 x 256 took 1.3 ms in fp32 and 75 ms in bf16). So ``auto`` takes bf16
only on AMX, and a forced ``bf16`` elsewhere warns.

Only the matmuls of the hidden layers change dtype. Master weights, optimiser state, the output
layers (Q and the action distribution), the losses, targets, entropy and alpha stay float32,
and so do checkpoints.
"""

from __future__ import annotations

import sys

import torch

from sophy.core.errors import SophyInputError

PRECISIONS = ("auto", "fp32", "bf16")


def cpu_bf16_units() -> str:
    """``"amx"`` (bf16 matrix tiles), ``"avx512-bf16"`` (bf16 dot-product vectors only) or
    ``"none"``, as torch's own CPU feature check sees this machine."""
    try:
        if torch.cpu._is_amx_tile_supported():
            return "amx"
        if torch.cpu._is_avx512_bf16_supported():
            return "avx512-bf16"
    except AttributeError:  # an older torch without the checks: assume none
        pass
    return "none"


def resolve_precision(requested: str, units: str | None = None, warn=None) -> str:
    """The precision a learner or policy runs at: ``"bf16"`` or ``"fp32"``.

    ``auto`` is bf16 exactly where ``units`` (default: :func:`cpu_bf16_units`) is ``"amx"``.
    """
    if requested not in PRECISIONS:
        raise SophyInputError(f"algo: precision must be one of {', '.join(PRECISIONS)}, got {requested!r}")
    units = cpu_bf16_units() if units is None else units
    if requested == "auto":
        return "bf16" if units == "amx" else "fp32"
    if requested == "bf16" and units != "amx":
        (warn or _stderr)(f"warning: algo.precision=bf16 on a CPU without bf16 matrix units ({units}): "
                          "torch emulates bf16 here and the learner runs far slower than in fp32")
    return requested


def precision_label(precision: str, units: str | None = None) -> str:
    """The run param ``learner.precision``: ``bf16-amx``, ``bf16-emulated`` or ``fp32``."""
    if precision == "fp32":
        return "fp32"
    units = cpu_bf16_units() if units is None else units
    return "bf16-amx" if units == "amx" else f"bf16-{'emulated' if units == 'none' else units}"


def compute_dtype(precision: str) -> torch.dtype | None:
    """The networks' ``compute_dtype`` for a resolved precision (None: plain float32)."""
    return torch.bfloat16 if precision == "bf16" else None


def _stderr(message: str) -> None:
    print(message, file=sys.stderr)
