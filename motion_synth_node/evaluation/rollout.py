"""Autoregressive rollouts through any MotionPredictor, batched (ROS-free).

Each step predicts one horizon of T_f frames from the last T_s frames (the seed
at first, then seed and generated frames together), exactly as the node keeps
an avatar moving.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from motion_synth_node.predictor import MotionPredictor


def steps_for(frames: int, predictor: MotionPredictor) -> int:
    """Return how many horizons cover ``frames`` generated frames."""
    return max(1, math.ceil(frames / predictor.future_frames))


def rollout(predictor: MotionPredictor, seed: np.ndarray, controls: np.ndarray, frames: int,
            generator: torch.Generator | None = None, batch_size: int = 256) -> np.ndarray:
    """Return ``frames`` generated frames (B, frames, J, 3) continuing seeds (B, T_s, J, 3).

    Args:
        predictor: the model.
        seed: (B, T_s, J, 3) metres.
        controls: (B, L) one control for the whole rollout, or (S, B, L) one per
            horizon step (S = steps_for(frames)), for label switches.
        frames: number of frames to generate.
        generator: torch.Generator for the predictor's noise (reproducible).
        batch_size: motions per predictor call.

    """
    seed = np.asarray(seed, dtype=np.float32)
    controls = np.asarray(controls, dtype=np.float32)
    steps = steps_for(frames, predictor)
    if controls.ndim == 2:
        controls = np.broadcast_to(controls, (steps, *controls.shape))
    if controls.shape[:2] != (steps, seed.shape[0]):
        raise ValueError(f'controls must be (B, L) or ({steps}, B, L) for {frames} frames, '
                         f'got {controls.shape}')
    if seed.shape[1] < predictor.seed_frames:
        raise ValueError(f'seed has {seed.shape[1]} frames; the predictor needs {predictor.seed_frames}')
    outputs = []
    for start in range(0, seed.shape[0], batch_size):
        stop = start + batch_size
        motion = seed[start:stop, -predictor.seed_frames:]
        generated = []
        for step in range(steps):
            control = np.array(controls[step, start:stop], dtype=np.float32)  # writable copy
            future = np.asarray(predictor.predict(motion[:, -predictor.seed_frames:], control,
                                                  generator=generator), dtype=np.float32)
            if future.shape[1:] != (predictor.future_frames, *seed.shape[2:]):
                raise ValueError(f'{predictor.name} returned {future.shape}, expected '
                                 f'(B, {predictor.future_frames}, {seed.shape[2]}, 3)')
            generated.append(future)
            motion = np.concatenate([motion[:, -predictor.seed_frames:], future], axis=1)
        outputs.append(np.concatenate(generated, axis=1)[:, :frames])
    return np.concatenate(outputs, axis=0)
