"""An action recogniser trained on real motion only, to judge label control of generated motion.

It is independent of the training classifier C (which the generator learns to
fool): a small 1D-conv network over windows of W frames, each canonicalised on
its last frame (translation in xy and heading removed), positions normalised
with statistics of the real training windows, plus frame-to-frame velocities
(so a frozen pose is told apart from an action that holds a pose). Saved as safetensors weights plus JSON
metadata (no pickle).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file
from torch import nn

from motion_synth_node.data.canonical import canonicalize
from motion_synth_node.data.normalization import Normalizer
from motion_synth_node.errors import CheckpointError
from motion_synth_node.skeleton import Skeleton

FORMAT = 'motion_synth_node.recognizer/2'


@dataclass
class RecognizerConfig:
    """Architecture and training knobs of the recogniser.

    Attributes:
        window_frames: W, frames per classified window (1 s at 30 fps).
        channels: width of the conv layers.
        dropout: dropout before the output layer.
        steps: optimiser steps of each network.
        batch_size: windows per step.
        learning_rate: Adam learning rate.
        weight_decay: Adam weight decay.
        seed: torch/numpy seed of initialisation and crops.
        still_fraction: share of each batch replaced by a frozen pose (one frame
            of a real window held still), labelled with an extra "still" class,
            so a model that stops moving is not credited with its seed's label.
        noise_m: std of Gaussian noise (metres) added to training crops.
        ensemble: independently trained networks whose probabilities are
            averaged (the held-out takes are few, one network's luck is large).

    """

    window_frames: int = 30
    channels: int = 64
    dropout: float = 0.2
    steps: int = 1500
    batch_size: int = 64
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    still_fraction: float = 0.15
    noise_m: float = 0.01
    ensemble: int = 5

    @classmethod
    def from_dict(cls, data: dict | None) -> RecognizerConfig:
        """Build from a dict; ValueError names unknown keys."""
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f'unknown recognizer option(s) {unknown}; known: {sorted(known)}')
        return cls(**data)


class RecognizerNet(nn.Module):
    """(B, W, F) window features (F = 2 * J * 3: positions, velocities) -> (B, L + 1) logits."""

    def __init__(self, num_features: int, num_labels: int, channels: int, dropout: float):
        super().__init__()
        self.features = nn.Sequential(
            nn.Conv1d(num_features, channels, 5, padding=2), nn.ReLU(),        # (B, C, W)
            nn.Conv1d(channels, channels, 5, stride=2, padding=2), nn.ReLU(),  # (B, C, W / 2)
            nn.Conv1d(channels, channels, 3, stride=2, padding=1), nn.ReLU(),  # (B, C, W / 4)
        )
        self.head = nn.Sequential(nn.Dropout(dropout), nn.Linear(channels, num_labels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return logits (B, L) of windows (B, W, F)."""
        hidden = self.features(x.transpose(1, 2))  # (B, C, W')
        return self.head(hidden.mean(dim=2))       # global average over time


class RecognizerEnsemble(nn.Module):
    """Members' averaged probabilities: (B, W, F) -> (B, L + 1) log-probabilities."""

    def __init__(self, members: int, num_features: int, num_labels: int, channels: int, dropout: float):
        super().__init__()
        self.members = nn.ModuleList(RecognizerNet(num_features, num_labels, channels, dropout)
                                     for _ in range(members))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return log of the mean member probability (B, L + 1)."""
        probabilities = torch.stack([member(x).softmax(dim=1) for member in self.members]).mean(dim=0)
        return probabilities.clamp_min(1e-12).log()


class ActionRecognizer:
    """Classifies windows (B, W, J, 3) of motion in metres, any world frame, into label_names.

    Index ``len(label_names)`` (:attr:`still_index`) means "still": no action.
    """

    def __init__(self, net: RecognizerEnsemble, skeleton: Skeleton, label_names, normalizer: Normalizer,
                 velocity_scale: float, config: RecognizerConfig, info: dict | None = None):
        self.net = net.eval()
        self.velocity_scale = float(velocity_scale)
        self.skeleton = skeleton
        self.label_names = list(label_names)
        self.normalizer = normalizer
        self.config = config
        self.info = dict(info or {})

    @property
    def still_index(self) -> int:
        """The label index reported for a motion that does not move."""
        return len(self.label_names)

    @property
    def window_frames(self) -> int:
        """W, frames per classified window."""
        return self.config.window_frames

    def _inputs(self, windows: np.ndarray) -> torch.Tensor:
        windows = np.asarray(windows, dtype=np.float32)
        expected = (self.window_frames, self.skeleton.num_joints, 3)
        if windows.ndim != 4 or windows.shape[1:] != expected:
            raise ValueError(f'windows must be (B, {expected[0]}, {expected[1]}, 3), got {windows.shape}')
        return _features(windows, self.skeleton, self.normalizer, self.velocity_scale)

    def logits(self, windows: np.ndarray) -> np.ndarray:
        """Return logits (B, L + 1) of windows (B, W, J, 3); the last column is "still"."""
        with torch.no_grad():
            return self.net(self._inputs(windows)).numpy()

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """Return the label index (B,) of each window (B, W, J, 3)."""
        return self.logits(windows).argmax(axis=1)

    def predict_sequence(self, motion: np.ndarray, stride: int = 1) -> np.ndarray:
        """Return labels (N, K) of windows ending at frames W-1, W-1+stride, ... of motions (N, T, J, 3)."""
        motion = np.asarray(motion, dtype=np.float32)
        ends = np.arange(self.window_frames - 1, motion.shape[1], stride)
        if ends.size == 0:
            raise ValueError(f'motions of {motion.shape[1]} frames are shorter than a window '
                             f'({self.window_frames})')
        windows = np.stack([motion[:, end + 1 - self.window_frames:end + 1] for end in ends], axis=1)
        flat = windows.reshape(-1, *windows.shape[2:])
        return self.predict(flat).reshape(motion.shape[0], len(ends))

    def accuracy(self, windows: np.ndarray, labels: np.ndarray) -> float:
        """Return the fraction of windows (N, W, J, 3) classified as their label (N,)."""
        return float(np.mean(self.predict(windows) == np.asarray(labels)))

    def save(self, path) -> Path:
        """Write weights and metadata to ``path`` (safetensors); return the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        metadata = {
            'format': FORMAT,
            'skeleton': self.skeleton.to_json(),
            'label_names': json.dumps(self.label_names),
            'normalizer': json.dumps(self.normalizer.to_dict()),
            'velocity_scale': repr(self.velocity_scale),
            'config': json.dumps(asdict(self.config)),
            'info': json.dumps(self.info),
        }
        tensors = {name: tensor.detach().contiguous() for name, tensor in self.net.state_dict().items()}
        save_file(tensors, str(path), metadata=metadata)
        return path

    @classmethod
    def load(cls, path) -> ActionRecognizer:
        """Read a recogniser written by :meth:`save`; CheckpointError says what is wrong."""
        path = Path(path)
        if not path.is_file():
            raise CheckpointError(f'{path}: no such recognizer file')
        try:
            tensors = load_file(str(path))
            with safe_open(str(path), framework='pt') as handle:
                metadata = handle.metadata() or {}
            if metadata.get('format') != FORMAT:
                raise CheckpointError(f'{path}: not a recognizer file (format {metadata.get("format")!r})')
            skeleton = Skeleton.from_json(metadata['skeleton'])
            label_names = json.loads(metadata['label_names'])
            normalizer = Normalizer.from_dict(json.loads(metadata['normalizer']))
            config = RecognizerConfig.from_dict(json.loads(metadata['config']))
            velocity_scale = float(metadata['velocity_scale'])
            net = RecognizerEnsemble(config.ensemble, skeleton.num_joints * 6, len(label_names) + 1,
                                     config.channels, config.dropout)
            net.load_state_dict(tensors)
            return cls(net, skeleton, label_names, normalizer, velocity_scale, config,
                       json.loads(metadata.get('info', '{}')))
        except CheckpointError:
            raise
        except (SafetensorError, OSError, KeyError, ValueError, RuntimeError, TypeError) as error:
            raise CheckpointError(f'{path}: unreadable recognizer file ({error})') from None


def _features(windows: np.ndarray, skeleton: Skeleton, normalizer: Normalizer,
              velocity_scale: float) -> torch.Tensor:
    """Return (B, W, 2 * J * 3) features of windows (B, W, J, 3).

    Canonicalised on the last frame; normalised positions, then velocities
    (frame differences, the first frame's 0) divided by ``velocity_scale``.
    """
    local = np.asarray(canonicalize(windows, windows.shape[1] - 1, skeleton)[0], dtype=np.float32)
    normalised = normalizer.normalize(local)
    velocity = np.diff(local, axis=1, prepend=local[:, :1]) / velocity_scale
    features = np.concatenate([normalised, velocity], axis=-1)  # (B, W, J, 6)
    return torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32)).flatten(2)


def _crops(windows: np.ndarray, starts: np.ndarray, indices: np.ndarray, width: int) -> np.ndarray:
    return np.stack([windows[i, s:s + width] for i, s in zip(indices, starts, strict=True)])


def train_recognizer(windows: np.ndarray, labels: np.ndarray, skeleton: Skeleton, label_names,
                     config: RecognizerConfig | None = None, progress: bool = True) -> ActionRecognizer:
    """Train on real windows (N, T, J, 3) with labels (N,); random W-frame crops; return the recogniser.

    Each step takes a batch of random windows and a random W-frame crop of each,
    re-canonicalised on the crop's last frame, so it learns from every position
    in the windows and sees the same inputs as at evaluation.
    """
    config = config or RecognizerConfig()
    windows = np.asarray(windows, dtype=np.float32)
    labels = np.asarray(labels, dtype=np.int64)
    width = config.window_frames
    if windows.ndim != 4 or windows.shape[1] < width:
        raise ValueError(f'training windows must be (N, T >= {width}, J, 3), got {windows.shape}')
    if len(labels) != len(windows) or len(windows) == 0:
        raise ValueError(f'{len(windows)} windows but {len(labels)} labels')
    rng = np.random.default_rng(config.seed)
    torch.manual_seed(config.seed)
    # normalisation statistics over canonicalised crops (all crop starts of a subsample)
    sample = rng.choice(len(windows), size=min(len(windows), 512), replace=False)
    starts = rng.integers(0, windows.shape[1] - width + 1, size=len(sample))
    crops = _crops(windows, starts, sample, width)
    local = np.asarray(canonicalize(crops, width - 1, skeleton)[0], dtype=np.float32)
    normalizer = Normalizer.fit(local)
    velocity_scale = max(float(np.diff(local, axis=1).std()), 1e-4)
    still = len(label_names)
    if config.ensemble < 1:
        raise ValueError(f'ensemble must be at least 1, got {config.ensemble}')
    net = RecognizerEnsemble(config.ensemble, skeleton.num_joints * 6, len(label_names) + 1, config.channels,
                             config.dropout)
    # balance labels: sample windows with probability inversely proportional to their label's count
    counts = np.bincount(labels, minlength=len(label_names)).astype(np.float64)
    weights = 1.0 / counts[labels]
    weights /= weights.sum()
    steps = range(config.steps * config.ensemble)
    if progress:
        from tqdm import tqdm
        steps = tqdm(steps, desc='recognizer', unit='step', leave=False)
    net.train()
    for step in steps:
        member = net.members[step // config.steps]
        if step % config.steps == 0:
            optimiser = torch.optim.Adam(member.parameters(), lr=config.learning_rate,
                                         weight_decay=config.weight_decay)
        batch = rng.choice(len(windows), size=config.batch_size, p=weights)
        starts = rng.integers(0, windows.shape[1] - width + 1, size=len(batch))
        crops = _crops(windows, starts, batch, width)
        targets = labels[batch].copy()
        frozen = rng.random(len(batch)) < config.still_fraction
        if frozen.any():
            held = rng.integers(0, width, size=int(frozen.sum()))
            crops[frozen] = crops[frozen, held][:, None]
            targets[frozen] = still
        crops = crops + rng.normal(0.0, config.noise_m, size=crops.shape).astype(np.float32)
        inputs = _features(crops, skeleton, normalizer, velocity_scale)
        loss = nn.functional.cross_entropy(member(inputs), torch.from_numpy(targets))
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return ActionRecognizer(net.eval(), skeleton, label_names, normalizer, velocity_scale, config,
                            info={'train_windows': int(len(windows)), 'final_loss': float(loss.item())})
