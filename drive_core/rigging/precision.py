"""The number format of the diffusion models' matrix products at inference.

On a CPU that multiplies bfloat16 natively (AVX512-BF16 or AMX), the body and secondary
samplers run their transformers under torch's CPU autocast to bfloat16: products and
attention in bfloat16 with float32 accumulation, normalisation and everything outside the
networks (the sampler's steps, the consensus, the geometry) in float32. Elsewhere bfloat16
products are emulated and slower, so they stay float32. `DRIVE_PRECISION` overrides the choice:
"float32" keeps float32 everywhere (the rig a CPU without bfloat16 makes), "bfloat16" forces it
(slow without native support), "auto" (the default) is the rule above.
"""

from __future__ import annotations

import contextlib
import functools
import os

import torch

from drive_core.errors import DriveValueError

MODES = ("auto", "float32", "bfloat16")
ENVIRONMENT = "DRIVE_PRECISION"


@functools.cache
def native_bfloat16() -> bool:
    """Whether this CPU computes bfloat16 products in hardware (AVX512-BF16 or AMX tiles)."""
    return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


def precision_mode() -> str:
    """The mode `DRIVE_PRECISION` asks for (MODES; "auto" when unset)."""
    mode = os.environ.get(ENVIRONMENT, "auto").strip().lower() or "auto"
    if mode not in MODES:
        raise DriveValueError(f"{ENVIRONMENT}={mode!r}: use one of {', '.join(MODES)}")
    return mode


def uses_bfloat16() -> bool:
    """Whether `sampler_products` runs the samplers' products in bfloat16 here."""
    mode = precision_mode()
    return mode == "bfloat16" or (mode == "auto" and native_bfloat16())


def sampler_products() -> contextlib.AbstractContextManager:
    """The context the diffusion samplers run in: CPU autocast to bfloat16 where `uses_bfloat16`,
    else none. Tensors made inside may be bfloat16; callers cast what they keep to float32."""
    if uses_bfloat16():
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()
