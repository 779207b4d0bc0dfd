"""The predictor interface every model sits behind, and the zero-velocity baseline (ROS-free).

A predictor maps a seed window in metres (any world frame, REP-103, z up) and a
control vector to the next horizon in the same frame. Canonicalisation,
normalisation and the network stay inside; the synthesizer, the node and the
evaluation only ever see metres.
"""
from __future__ import annotations

from dataclasses import asdict, is_dataclass

import numpy as np

from motion_synth_node.skeleton import Skeleton


def model_variant(kind: str, network_config: dict, train_config: dict | None = None,
                  extra: dict | None = None) -> str:
    """Return the paper variant a model is, from its kind and configs (the one rule for names in reports).

    An explicit ``variant`` in ``extra`` or the training config wins; otherwise
    lstm -> ``lstm``, simlpe -> ``simlpe``; a gan with a siMLPe generator
    backbone -> ``simlpe_wgan_gp``; without generator attention -> ``wgan_gp``;
    with skeleton and blend loss weights both 0 -> ``attention_wgan_gp_no_skel_blend``;
    other gans -> ``attention_wgan_gp``.
    """
    train_config = train_config or {}
    for holder in (extra or {}, train_config):
        if isinstance(holder.get('variant'), str):
            return holder['variant']
    if kind != 'gan':
        return str(kind)
    network_config = network_config or {}
    if network_config.get('backbone') == 'simlpe':
        return 'simlpe_wgan_gp'
    if not network_config.get('attention', True):
        return 'wgan_gp'
    loss = train_config.get('loss') or {}
    if loss.get('skeleton', 1) == 0 and loss.get('blend', 1) == 0:
        return 'attention_wgan_gp_no_skel_blend'
    return 'attention_wgan_gp'


def predict_canonical(network, normalizer, skeleton: Skeleton, local, control, noise=None, generator=None,
                      reproject_bones: bool = True):
    """One horizon of a network from seeds canonical on their last frame, in that frame.

    Args:
        network: a model network (a generator's ``infer`` path is used where it has one).
        normalizer: the dataset Normalizer.
        skeleton: the joint topology (bones).
        local: (B, T_s, J, 3) seeds, metres, canonical on frame T_s - 1.
        control: (B, L) label weights.
        noise, generator: the network's noise, or the RNG it draws it from.
        reproject_bones: put every bone of the future onto the seed's mean bone lengths.

    Returns (B, T_f, J, 3) metres, the frame of ``local``.
    """
    from motion_synth_node.models.bones import bone_lengths, reproject_bone_lengths

    forward = getattr(network, 'infer', network)                  # the generator's inference path
    future = normalizer.denormalize(forward(normalizer.normalize(local), control, noise=noise,
                                            generator=generator))
    if reproject_bones:
        lengths = bone_lengths(local, skeleton).mean(dim=1, keepdim=True)                  # (B, 1, S)
        future = reproject_bone_lengths(future, lengths, skeleton)
    return future


class MotionPredictor:
    """Base class: seed (B, T_s, J, 3) + control (B, L) -> future (B, T_f, J, 3), metres.

    Attributes:
        skeleton: joint order of every array.
        label_names: L action labels; control vectors index them.
        fps: frame rate of seeds and futures.
        seed_frames: T_s, frames of seed a prediction needs.
        future_frames: T_f, frames one prediction returns.
        seed_windows: label -> (T_s, J, 3) real seed window, so a consumer
            can start moving before any input arrives.
        motion_db: a MotionDatabase of real frames per label (the synthesizer's
            run-time guards search it), or None.

    """

    name = 'predictor'

    def __init__(self, skeleton: Skeleton, label_names, fps: float, seed_frames: int,
                 future_frames: int, seed_windows: dict[str, np.ndarray] | None = None):
        self.skeleton = skeleton
        self.label_names = list(label_names)
        self.fps = float(fps)
        self.seed_frames = int(seed_frames)
        self.future_frames = int(future_frames)
        self.seed_windows = {label: np.asarray(window, dtype=np.float32)
                             for label, window in (seed_windows or {}).items()}
        self.motion_db = None

    @property
    def num_labels(self) -> int:
        """Number of action labels L."""
        return len(self.label_names)

    def label_vector(self, label: str) -> np.ndarray:
        """Return the one-hot (L,) control for ``label``; ValueError lists the valid labels."""
        if label not in self.label_names:
            raise ValueError(f'unknown label {label!r}; valid labels: {", ".join(self.label_names)}')
        vector = np.zeros(self.num_labels, dtype=np.float32)
        vector[self.label_names.index(label)] = 1.0
        return vector

    def check_inputs(self, seed: np.ndarray, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Validate shapes; return float32 seed (B, T_s, J, 3) and control (B, L)."""
        seed = np.asarray(seed, dtype=np.float32)
        control = np.asarray(control, dtype=np.float32)
        expected = (self.seed_frames, self.skeleton.num_joints, 3)
        if seed.ndim != 4 or seed.shape[1:] != expected:
            raise ValueError(f'seed must be (B, {expected[0]}, {expected[1]}, 3), got {seed.shape}')
        if control.shape != (seed.shape[0], self.num_labels):
            raise ValueError(f'control must be ({seed.shape[0]}, {self.num_labels}), got {control.shape}')
        return seed, control

    def predict(self, seed: np.ndarray, control: np.ndarray, generator=None) -> np.ndarray:
        """Return the future (B, T_f, J, 3) continuing ``seed`` under ``control``.

        Args:
            seed: (B, T_s, J, 3) metres, any world frame.
            control: (B, L) label weights (one-hot, or a blend summing to 1).
            generator: optional torch.Generator for models that sample noise, or a
                sequence of B of them (row b's noise drawn from the b-th).

        """
        raise NotImplementedError


class ZeroVelocityPredictor(MotionPredictor):
    """Baseline: repeat the last seed frame for the whole horizon."""

    name = 'zero_velocity'

    def predict(self, seed, control, generator=None):
        """Return the last seed frame repeated: (B, T_f, J, 3)."""
        seed, control = self.check_inputs(seed, control)
        return np.repeat(seed[:, -1:], self.future_frames, axis=1)


class NetworkPredictor(MotionPredictor):
    """A trained forecasting network (GAN generator, LSTM or siMLPe) behind the predictor interface.

    predict(): canonicalise the seed on its last frame, normalise, run the
    network, denormalise, optionally re-project every bone (root outwards) onto
    the seed's mean bone lengths, and map back to the seed's world frame.
    After :meth:`trace` that whole path runs as one frozen TorchScript graph.
    Built by ``motion_synth_node.checkpoint.load_predictor``.
    """

    def __init__(self, network, *, kind: str, skeleton: Skeleton, normalizer, label_names, fps: float,
                 seed_frames: int, future_frames: int, seed_windows=None, device: str = 'cpu',
                 reproject_bones: bool = True):
        super().__init__(skeleton, label_names, fps, seed_frames, future_frames, seed_windows)
        import torch

        self.kind = kind
        config = getattr(network, 'config', None)      # load_predictor refines the name from its metadata
        self.name = model_variant(kind, asdict(config) if is_dataclass(config) else {})
        self.device = torch.device(device)
        self.network = network.to(self.device).eval()
        self.normalizer = normalizer
        self.reproject_bones = bool(reproject_bones)
        self.metadata = {}
        self.traced = None               # the frozen TorchScript graph of the predict path, after trace()

    def sample_noise(self, batch: int, generator=None):
        """Return the (B, Z) noise the network would draw itself, or None for a network without noise.

        ``generator``: one torch.Generator (or None: torch's default), or a sequence of
        B of them, row b drawn from the b-th.
        """
        if not getattr(self.network.config, 'noise_dim', 0):
            return None
        if isinstance(generator, (list, tuple)):
            if len(generator) != batch:
                raise ValueError(f'{len(generator)} generators for a batch of {batch}')
            import torch

            return torch.cat([self.network.sample_noise(1, self.device, row) for row in generator])
        return self.network.sample_noise(batch, self.device, generator)

    def predict_tensor(self, seed, control, generator=None, noise=None):
        """Torch path of :meth:`predict`: seed (B, T_s, J, 3), control (B, L) tensors -> (B, T_f, J, 3)."""
        from motion_synth_node.data.canonical import heading_frame, rotate_rows, z_rotation

        # canonicalize / to_world on the last seed frame, with one rotation and its transpose
        origin, yaw = heading_frame(seed.select(1, -1), self.skeleton)
        origin = origin.unsqueeze(1).unsqueeze(1)                                       # (B, 1, 1, 3)
        to_world = z_rotation(yaw)                                                      # (B, 3, 3)
        local = rotate_rows(seed - origin, to_world.transpose(1, 2))
        if noise is None and isinstance(generator, (list, tuple)):       # one generator per row
            noise, generator = self.sample_noise(seed.shape[0], generator), None
        future = predict_canonical(self.network, self.normalizer, self.skeleton, local, control, noise,
                                   generator, self.reproject_bones)
        return rotate_rows(future, to_world) + origin

    def predict_path(self):
        """Return :meth:`predict_tensor` as an eval-mode ``nn.Module``: (seed, control[, noise]) -> future.

        What :meth:`trace` traces (and what a benchmark may export or compile); it holds the network.
        """
        import torch

        predictor = self

        class PredictPath(torch.nn.Module):
            def __init__(self):
                super().__init__()
                self.network = predictor.network

            def forward(self, seed, control, noise=None):
                return predictor.predict_tensor(seed, control, noise=noise)

        return PredictPath().eval()

    def trace(self):
        """Run :meth:`predict` through a frozen TorchScript trace of :meth:`predict_tensor` from now on.

        The same numbers for every batch size (the noise is drawn outside the
        graph, from the same generator), in about half the CPU time of batch 1
        (the model card's Speed). The network's weights stop requiring
        gradients: a traced predictor is for inference only. torch.jit is
        deprecated upstream for torch.compile, which needs a C++ compiler on
        the robot; compiled, the generators were slower here than this trace
        and the LSTM 3-6 % faster (benchmarks/predictor_timing_compiled.json);
        the pinned torch still has
        it, and a failure here is the caller's to catch (the node then runs eager).
        """
        import warnings

        import torch

        self.network.requires_grad_(False)
        window = next(iter(self.seed_windows.values()), None)     # any real pose traces the same graph
        if window is None:
            window = np.zeros((self.seed_frames, self.skeleton.num_joints, 3), np.float32)
        example = np.repeat(np.asarray(window, dtype=np.float32)[None], 2, axis=0)
        seed = torch.from_numpy(example).to(self.device)
        control = np.repeat(self.label_vector(self.label_names[0])[None], 2, axis=0)
        control = torch.from_numpy(control).to(self.device)
        noise = self.sample_noise(2)
        inputs = (seed, control) if noise is None else (seed, control, noise)
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter('ignore', torch.jit.TracerWarning)     # shapes are fixed but the batch
            warnings.simplefilter('ignore', DeprecationWarning)
            traced = torch.jit.trace(self.predict_path(), inputs, check_trace=False)
            traced = torch.jit.optimize_for_inference(torch.jit.freeze(traced))
            for _ in range(3):                                           # the profiling runs
                traced(*inputs)
        self.traced = traced
        return self

    def predict(self, seed, control, generator=None):
        """Return the future (B, T_f, J, 3) metres in the seed's frame; see :class:`MotionPredictor`."""
        import torch

        seed, control = self.check_inputs(seed, control)
        with torch.inference_mode():
            seed, control = torch.from_numpy(seed).to(self.device), torch.from_numpy(control).to(self.device)
            if self.traced is None:
                future = self.predict_tensor(seed, control, generator)
            else:
                noise = self.sample_noise(seed.shape[0], generator)
                future = self.traced(seed, control) if noise is None else self.traced(seed, control, noise)
        return future.cpu().numpy().astype(np.float32)


class GANPredictor(NetworkPredictor):
    """The Attention WGAN-GP generator (or an ablation) behind the predictor interface."""

    def __init__(self, network, **kwargs):
        super().__init__(network, kind='gan', **kwargs)


class LSTMPredictor(NetworkPredictor):
    """The single-layer LSTM baseline behind the predictor interface (frame-by-frame rollout)."""

    def __init__(self, network, **kwargs):
        super().__init__(network, kind='lstm', **kwargs)


class SiMLPePredictor(NetworkPredictor):
    """The siMLPe baseline (Guo et al. 2023) behind the predictor interface (the whole horizon at once)."""

    def __init__(self, network, **kwargs):
        super().__init__(network, kind='simlpe', **kwargs)
