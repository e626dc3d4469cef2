"""The noise schedule and sampler of GSDiff, a plain object kept apart from the denoiser network.

Training is DDPM: x_t = √ᾱ_t·x_0 + √(1−ᾱ_t)·ε with t uniform in [0, T). The denoiser predicts
v = √ᾱ_t·ε − √(1−ᾱ_t)·x_0 (Salimans & Ho's v-parameterisation), so x_0 = √ᾱ_t·x_t − √(1−ᾱ_t)·v:
at low noise the network only adds a small correction to its input. (Predicting x_0 directly
trained to a denoiser that ignored x_t and answered from the condition alone, 5% of the height
off even at t = 0.) Sampling is DDIM with η = 0 over `steps` evenly spaced timesteps, driven by
the x_0 estimates.

**Inpainting** (`Known`): some tokens are given (kept joints) and the rest are sampled around
them. Two ways, both ending with the given tokens exactly: "replace" (RePaint without its
resampling jumps) overwrites the given tokens of x_t with their own noised values,
√ᾱ_t·x_0 + √(1−ᾱ_t)·ε with ε that token's starting noise, before every step; "x0" overwrites them
in each step's x_0 estimate, so the DDIM step carries them towards their values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import torch


@dataclass(frozen=True)
class NoiseSchedule:
    """Cosine ᾱ schedule (Nichol & Dhariwal) over `timesteps` steps."""

    timesteps: int = 1000

    def alpha_bar(self, t: torch.Tensor) -> torch.Tensor:
        """t (...,) integer or float timesteps in [0, T) -> ᾱ_t (...,)."""
        s = 0.008
        x = (t.float() + 1) / self.timesteps
        f = torch.cos((x + s) / (1 + s) * math.pi / 2) ** 2
        f0 = math.cos(s / (1 + s) * math.pi / 2) ** 2
        return (f / f0).clamp(1e-5, 0.9999)

    def add_noise(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x0 (B, ...), t (B,), noise like x0 -> x_t."""
        ab = self.alpha_bar(t).reshape(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    def v_target(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """The v the denoiser should output for x_t = add_noise(x0, t, noise)."""
        ab = self.alpha_bar(t).reshape(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * noise - (1 - ab).sqrt() * x0

    def x0_from_v(self, x_t: torch.Tensor, t: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """x_0 implied by the denoiser's v at x_t (t (B,))."""
        ab = self.alpha_bar(t).reshape(-1, *([1] * (x_t.dim() - 1)))
        return ab.sqrt() * x_t - (1 - ab).sqrt() * v

    def sample_timesteps(self, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
        return torch.randint(0, self.timesteps, (batch,), generator=generator)

    def inference_timesteps(self, steps: int) -> list[int]:
        """`steps` timesteps from T−1 down to 0, evenly spaced."""
        steps = max(1, min(int(steps), self.timesteps))
        return [int(round(x)) for x in torch.linspace(self.timesteps - 1, 0, steps).tolist()]

    def step(self, x_t: torch.Tensor, x0_pred: torch.Tensor, t: int, t_next: int | None) -> torch.Tensor:
        """One deterministic DDIM step from t to t_next (None: the end, returns x0_pred)."""
        if t_next is None:
            return x0_pred
        ab_t = self.alpha_bar(torch.tensor(t))
        ab_n = self.alpha_bar(torch.tensor(t_next))
        eps = (x_t - ab_t.sqrt() * x0_pred) / (1 - ab_t).sqrt()
        return ab_n.sqrt() * x0_pred + (1 - ab_n).sqrt() * eps

    def sample(self, denoise: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], shape: tuple[int, ...],
               steps: int, generator: torch.Generator | None = None, known: "Known | None" = None) -> torch.Tensor:
        """Run the sampler: denoise(x_t (shape), t (B,)) -> x0 prediction; returns the final x0.
        known: tokens that are given (inpainting); the noise drawn is the same with or without."""
        x = torch.randn(shape, generator=generator)
        noise = x.clone()
        times = self.inference_timesteps(steps)
        for i, t in enumerate(times):
            if known is not None and known.mode == "replace":
                x = known.apply(x, self.add_noise(known.values, torch.full((shape[0],), t), noise))
            x0 = denoise(x, torch.full((shape[0],), t, dtype=torch.long))
            if known is not None:
                x0 = known.apply(x0, known.values) if known.mode == "x0" or i + 1 == len(times) else x0
            x = self.step(x, x0, t, times[i + 1] if i + 1 < len(times) else None)
        return x


@dataclass(frozen=True)
class Known:
    """Given tokens for inpainting: mask (B, J) bool, values (B, J, D) x_0 (read where mask is
    set); mode "replace" or "x0" (see the module docstring)."""

    mask: torch.Tensor
    values: torch.Tensor
    mode: str = "replace"

    def __post_init__(self):
        if self.mode not in ("replace", "x0"):
            raise ValueError(f"inpainting mode must be 'replace' or 'x0', got {self.mode!r}")

    def apply(self, x: torch.Tensor, given: torch.Tensor) -> torch.Tensor:
        """x (B, J, D) with the masked tokens taken from `given` (B, J, D)."""
        return torch.where(self.mask[..., None], given, x)
