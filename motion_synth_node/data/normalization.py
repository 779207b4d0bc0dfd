"""Per-joint, per-axis mean/std normalisation, fit on the training split only."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion_synth_node.data.canonical import _is_torch

#: std below this (metres) is raised to it, so constant coordinates do not divide by ~0
STD_FLOOR = 1e-3


@dataclass
class Normalizer:
    """x_norm = (x - mean) / std with mean and std (J, 3) float32 metres."""

    mean: np.ndarray
    std: np.ndarray

    def __post_init__(self):
        self.mean = np.asarray(self.mean, dtype=np.float32)
        self.std = np.asarray(self.std, dtype=np.float32)
        if self.mean.shape != self.std.shape or self.mean.ndim != 2 or self.mean.shape[1] != 3:
            raise ValueError(f'mean and std must both be (J, 3), got {self.mean.shape} and {self.std.shape}')
        if not (np.isfinite(self.mean).all() and np.isfinite(self.std).all() and (self.std > 0).all()):
            raise ValueError('normalizer statistics must be finite with std > 0')

    @classmethod
    def fit(cls, windows: np.ndarray, std_floor: float = STD_FLOOR) -> Normalizer:
        """Fit on windows (N, T, J, 3) (the training split); std is floored at ``std_floor``."""
        windows = np.asarray(windows, dtype=np.float64)
        if windows.ndim != 4 or windows.shape[-1] != 3 or windows.shape[0] * windows.shape[1] == 0:
            raise ValueError(f'fit needs windows (N, T, J, 3) with N, T > 0, got {windows.shape}')
        flat = windows.reshape(-1, windows.shape[2], 3)
        return cls(mean=flat.mean(axis=0), std=np.maximum(flat.std(axis=0), std_floor))

    def _stats(self, x):
        if _is_torch(x):
            import torch
            return (torch.as_tensor(self.mean, dtype=x.dtype, device=x.device),
                    torch.as_tensor(self.std, dtype=x.dtype, device=x.device))
        dtype = x.dtype if np.issubdtype(x.dtype, np.floating) else np.float32
        return self.mean.astype(dtype), self.std.astype(dtype)

    def normalize(self, x):
        """(..., J, 3) metres -> normalised, numpy or torch (same type out)."""
        mean, std = self._stats(x)
        return (x - mean) / std

    def denormalize(self, x):
        """Inverse of :meth:`normalize`."""
        mean, std = self._stats(x)
        return x * std + mean

    def to_dict(self) -> dict:
        """Return a JSON-able dict."""
        return {'mean': self.mean.tolist(), 'std': self.std.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> Normalizer:
        """Build from :meth:`to_dict` output."""
        try:
            return cls(mean=data['mean'], std=data['std'])
        except (KeyError, TypeError) as error:
            raise ValueError(f'bad normalizer description: {error!r}') from None
