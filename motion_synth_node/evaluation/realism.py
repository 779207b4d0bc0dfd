"""Does the served motion look like the asked action? Realism of long rollouts of the served path.

Every rollout goes through :class:`motion_synth_node.synthesizer.Synthesizer`
(``next_horizon`` with its run-time options, guards included), the path the
node serves, not the bare predictor. Per conditioned label, from its own
stored seed window and after a switch from other labels, over rollouts of
``seconds`` (10 s and 60 s by default; a shorter one is the prefix of the
longest), the last half of each rollout is compared with the real training
frames of the label. Definitions (also in ``docs/evaluation.md``):

- nearest-pose distance (mm): every frame canonicalised (``pose_match``:
  root x, y removed, root height kept, hip axis turned to one heading), the
  mean over joints of the Euclidean distance to the nearest real training
  frame of the label (mirror-augmented frames included, as in training);
  the median over the frames. A frozen real pose scores 0: read it with the speed.
- speed ratio: limb speed of generated / real motion of the label, limb speed =
  mean over joints and frame steps of |d/dt (x_j - mean_k x_k)| (joints
  relative to the joint mean, so walking on the spot and walking forward
  compare on the limbs).
- pelvis-height ratio: median generated root height / median real of the label.
- seam step ratio: mean over the horizon seams of the mean joint step from the
  last played frame of a horizon to the first frame of the next, divided by
  the mean real frame step (mean joint displacement per frame) of the label.
- seam continuity (not a target): the same mean seam step divided by the mean of
  the steps just before and just after each seam; 1 where the motion flows
  through the seams whatever its speed there, < 1 where it stops at them, > 1
  where it jumps. Where the seams keep falling on the same phases of a motion
  (a loop of a whole number of horizons), the step ratio reads that phase's
  speed and this one still reads the seam.
- foot-below-floor depth (mm): per frame, max(0, floor - lowest foot joint
  height); the floor is the lowest height any foot joint reaches in the real
  training frames (all labels): real motion scores 0. Mean and max over the frames.
- recogniser ratio: the independent recogniser's accuracy on the generated
  frames (windows every ``recognizer_stride`` frames, all inside the last
  half) divided by its accuracy, at the same stride, on the label's real
  reference windows (held-out where the label has a held-out take, else
  training windows, which the recogniser was trained on).

Real-against-real reference rows: another take of the label where the data
has one (its held-out take against the training take), else the mirrored
training take against the unmirrored one.
"""
from __future__ import annotations

import copy
import math
import re
import zlib
from dataclasses import dataclass, field, fields

import numpy as np

from motion_synth_node.errors import ConfigError
from motion_synth_node.evaluation.metrics import motion_energy
from motion_synth_node.pose_match import PoseBank, canonical_poses
from motion_synth_node.predictor import MotionPredictor

OWN = 'own_seed'
SWITCH = 'switch'
REAL = 'real'
QUANTITIES = ('pose_mm', 'speed_ratio', 'pelvis_ratio', 'seam_ratio', 'seam_continuity', 'energy_ratio',
              'foot_depth_mean_mm', 'foot_depth_max_mm', 'recognizer_ratio')
#: the targets of issue 9 (``realism.targets`` overrides): quantity -> (low, high), None = unbounded
DEFAULT_TARGETS = {'pose_mm': [None, 60.0], 'speed_ratio': [0.8, 1.2], 'pelvis_ratio': [0.9, 1.1],
                   'seam_ratio': [0.8, 1.2], 'recognizer_ratio': [0.9, None]}
_FOOT_WORDS = ('ankle', 'foot', 'toe', 'heel')


@dataclass
class RealismConfig:
    """The ``realism`` block of the evaluation config (``config/eval/default.yaml`` documents each key)."""

    enabled: bool = True
    seconds: list = field(default_factory=lambda: [10, 60])
    switch_from: list | str = field(default_factory=lambda: ['walk', 'run', 'punch', 'dance_a'])
    switch_lead_s: float = 2.0
    switch_seconds: list | None = None
    matrix_seconds: list = field(default_factory=lambda: [10])
    synthesizer_options: dict = field(default_factory=dict)
    variants: dict = field(default_factory=lambda: {'bare': {'motion_matching': False}})   # paper-comparable
    recognizer_stride: int = 10
    targets: dict = field(default_factory=lambda: {k: list(v) for k, v in DEFAULT_TARGETS.items()})

    @classmethod
    def from_dict(cls, data: dict | None, source: str = 'evaluation config realism') -> RealismConfig:
        """Build from a dict; ConfigError names unknown keys and bad values."""
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'{source}: unknown key(s) {unknown}; known keys: {sorted(known)}')
        targets = {k: list(v) for k, v in DEFAULT_TARGETS.items()}
        targets.update(data.pop('targets', None) or {})
        config = cls(**data, targets=targets)
        if not config.seconds or any(not isinstance(s, (int, float)) or s <= 0 for s in config.seconds):
            raise ConfigError(f'{source}: seconds must be positive numbers, got {config.seconds!r}')
        if config.switch_from != 'all' and not isinstance(config.switch_from, list):
            raise ConfigError(f'{source}: switch_from must be a list of labels or "all", '
                              f'got {config.switch_from!r}')
        if config.switch_seconds is not None and (not isinstance(config.switch_seconds, list) or any(
                not isinstance(s, (int, float)) or s <= 0 for s in config.switch_seconds)):
            raise ConfigError(f'{source}: switch_seconds must be null or positive numbers, '
                              f'got {config.switch_seconds!r}')
        if not isinstance(config.matrix_seconds, list) or any(
                not isinstance(s, (int, float)) or s <= 0 for s in config.matrix_seconds):
            raise ConfigError(f'{source}: matrix_seconds must be a list of positive numbers (or []), '
                              f'got {config.matrix_seconds!r}')
        if config.switch_lead_s < 0:
            raise ConfigError(f'{source}: switch_lead_s must be >= 0, got {config.switch_lead_s}')
        for name, options in {'synthesizer_options': config.synthesizer_options, **config.variants}.items():
            if not isinstance(options, dict):
                raise ConfigError(f'{source}: {name} must be a mapping of Synthesizer options, '
                                  f'got {options!r}')
        if not isinstance(config.recognizer_stride, int) or config.recognizer_stride < 1:
            raise ConfigError(f'{source}: recognizer_stride must be a positive integer')
        bad = sorted(set(config.targets) - set(QUANTITIES))
        if bad:
            raise ConfigError(f'{source}: targets for unknown quantities {bad}; quantities: {QUANTITIES}')
        return config

    def lengths(self, condition: str) -> list[float]:
        """Rollout lengths (s) measured for ``condition`` (switches: from switch_from and the matrix)."""
        if condition == OWN:
            return [float(s) for s in self.seconds]
        switch = self.seconds if self.switch_seconds is None else self.switch_seconds
        matrix = [] if self.switch_from == 'all' else self.matrix_seconds
        return sorted({float(s) for s in [*switch, *matrix]})

    def variant_options(self) -> dict:
        """Return variant name -> Synthesizer options: ``served`` first, then each of ``variants``."""
        return {'served': dict(self.synthesizer_options),
                **{name: {**self.synthesizer_options, **options} for name, options in self.variants.items()}}


# -- real motion of every label ---------------------------------------------------------------------
def _limb_steps(frames: np.ndarray) -> np.ndarray:
    """Return |x_j - mean_k x_k| per frame step (..., T - 1, J) in m of motion (..., T, J, 3)."""
    frames = np.asarray(frames, dtype=np.float64)
    relative = frames - frames.mean(axis=-2, keepdims=True)
    return np.linalg.norm(np.diff(relative, axis=-3), axis=-1)


def limb_speed(frames: np.ndarray, fps: float) -> float:
    """Return the limb speed (m/s) of motion (..., T, J, 3): mean of |d/dt (x_j - mean_k x_k)|."""
    return float(fps * _limb_steps(frames).mean())


def limb_speeds(frames: np.ndarray, fps: float) -> np.ndarray:
    """Return the :func:`limb_speed` (...) of each motion of frames (..., T, J, 3)."""
    return fps * _limb_steps(frames).mean(axis=(-2, -1))


def frame_step(frames: np.ndarray) -> float:
    """Return the mean joint displacement per frame (m) of motion (..., T, J, 3)."""
    return float(np.linalg.norm(np.diff(np.asarray(frames, dtype=np.float64), axis=-3), axis=-1).mean())


def foot_joints(skeleton, frames: np.ndarray) -> tuple[int, ...]:
    """Return the foot joints: names with ankle/foot/toe/heel, else the two lowest of frames (..., J, 3)."""
    names = [name.lower() for name in skeleton.joint_names]
    found = tuple(i for i, name in enumerate(names) if any(re.search(word, name) for word in _FOOT_WORDS))
    if found:
        return found
    heights = np.median(np.asarray(frames)[..., 2].reshape(-1, skeleton.num_joints), axis=0)
    return tuple(int(i) for i in np.argsort(heights)[:2])


def foot_depth_mm(frames: np.ndarray, feet, floor_z: float) -> np.ndarray:
    """Return max(0, floor - lowest foot height) per frame (...,) in mm of frames (..., J, 3)."""
    lowest = np.asarray(frames)[..., list(feet), 2].min(axis=-1)
    return 1000.0 * np.maximum(floor_z - lowest, 0.0)


def _unique_frames(windows: np.ndarray, skeleton) -> np.ndarray:
    """Return the distinct frames (M, J, 3) of windows (N, T, J, 3) (overlapping windows share frames)."""
    poses = canonical_poses(windows.reshape(-1, *windows.shape[-2:]), skeleton)
    rounded = np.ascontiguousarray(np.round(poses.reshape(len(poses), -1), 4) + 0.0)   # 0.1 mm, no -0
    keys = rounded.view(np.dtype((np.void, rounded.dtype.itemsize * rounded.shape[1])))[:, 0]
    _, first = np.unique(keys, return_index=True)
    return poses[np.sort(first)]


@dataclass
class RealismReference:
    """Real motion statistics per label (from the training windows) and the real-against-real rows.

    Attributes:
        bank: PoseBank of the distinct real training frames per label (mirror-augmented ones included).
        speed, pelvis_height, step: label -> limb speed (m/s), median root height (m), mean frame step (m).
        energy: label -> motion energy (m/s, the evaluation's energy ratio's: travel included).
        floor_z: lowest foot-joint height of the real training frames (m); feet: the foot joints.
        recognizer_real: label -> the recogniser's accuracy on the label's real reference windows.
        rows: real-against-real rows (one per label).

    """

    bank: PoseBank
    speed: dict
    pelvis_height: dict
    step: dict
    energy: dict
    floor_z: float
    feet: tuple
    recognizer_real: dict
    rows: list


def build_reference(data, recognizer_real_per_label: dict) -> RealismReference:
    """Return the real statistics of every label of ``data`` (an EvalData) and the real-against-real rows."""
    mirrored = getattr(data, 'train_mirrored', None)
    if mirrored is None:
        mirrored = np.zeros(len(data.train_labels), dtype=bool)
    # the real motion as trained: the evaluation's longer windows hold short one-shot clips longer
    windows, labels, trained_mirrored = getattr(data, 'as_trained', None) or (
        data.train_windows, data.train_labels, mirrored)
    reference = label_reference(windows, labels, trained_mirrored, data.label_names, data.skeleton, data.fps)
    reference.recognizer_real = dict(recognizer_real_per_label)
    reference.rows = _real_rows(data, reference, windows, labels, trained_mirrored)
    return reference


def label_reference(windows: np.ndarray, labels: np.ndarray, mirrored: np.ndarray, label_names, skeleton,
                    fps: float) -> RealismReference:
    """Return the real statistics per label of real training windows (N, T, J, 3) with labels (N,).

    ``mirrored`` (N,) marks mirror-augmented windows: in the pose bank (as in
    training), left out of speed, height and step. No real rows, no recogniser.
    """
    frames, speed, pelvis, step, energy = {}, {}, {}, {}, {}
    for index, label in enumerate(label_names):
        rows = labels == index
        if not rows.any():
            continue
        chosen = windows[rows]
        frames[label] = _unique_frames(chosen, skeleton)
        plain = chosen[~mirrored[rows]] if (~mirrored[rows]).any() else chosen
        speed[label] = limb_speed(plain, fps)
        pelvis[label] = float(np.median(plain[..., 0, 2]))
        step[label] = frame_step(plain)
        energy[label] = motion_energy(plain, fps)
    bank = PoseBank.from_sequences(skeleton, fps, frames, mirrored=False)
    feet = foot_joints(skeleton, windows)
    return RealismReference(bank=bank, speed=speed, pelvis_height=pelvis, step=step, energy=energy,
                            floor_z=float(windows[..., list(feet), 2].min()), feet=feet, recognizer_real={},
                            rows=[])


def reference_for_predictor(predictor, data_config=None) -> RealismReference:
    """Return the real statistics of the predictor's training data (its checkpoint's data config).

    ``data_config`` overrides; without either, ``config/data/pybullet.yaml``'s
    defaults (the shipped model's data). MotionDataError / ConfigError when
    that data cannot be prepared here.
    """
    from motion_synth_node.data.prepared import prepare_dataset

    if data_config is None:
        summary = (getattr(predictor, 'metadata', None) or {}).get('data_summary') or {}
        data_config = summary.get('data_config') or {'sources': ['pybullet']}
    dataset = prepare_dataset(data_config, progress=False)
    train = dataset.split('train')
    return label_reference(np.asarray(train.windows), np.asarray(train.labels),
                           np.asarray(train.mirrored, dtype=bool), dataset.label_names, dataset.skeleton,
                           dataset.fps)


def frames_realism(frames: np.ndarray, label: str, reference: RealismReference, fps: float) -> dict:
    """Return nearest-pose distance (median, mm), speed and pelvis-height ratios of frames (F, J, 3)."""
    distance, _ = reference.bank.nearest(label, frames)
    return {'pose_mm': float(np.median(distance)),
            'speed_ratio': limb_speed(frames, fps) / reference.speed[label],
            'pelvis_ratio': float(np.median(frames[:, 0, 2])) / reference.pelvis_height[label]}


def _real_rows(data, reference: RealismReference, train_windows, train_labels, mirrored) -> list:
    """Real against real: a held-out take against the training frames, else mirrored against unmirrored.

    ``train_windows`` (N, T, J, 3), ``train_labels`` (N,), ``mirrored`` (N,): the training
    windows the reference was built from.
    """
    rows = []
    split = data.reference_split
    for index, label in enumerate(data.label_names):
        if label not in reference.speed:
            continue
        if split.get(label, 'train') != 'train':
            query = data.reference_windows[data.reference_labels == index]
            bank, what = reference.bank, f'another take ({split[label]} split) against the training take'
        else:
            train = train_windows[(train_labels == index) & ~mirrored]
            if not len(train):
                continue
            from motion_synth_node.data.canonical import mirror
            query = mirror(train, data.skeleton)
            bank = PoseBank.from_sequences(data.skeleton, data.fps,
                                           {label: _unique_frames(train, data.skeleton)}, mirrored=False)
            what = 'mirrored training take against the unmirrored one'
        distance, _ = bank.nearest(label, _unique_frames(query, data.skeleton))   # each distinct real frame
        depth = foot_depth_mm(query, reference.feet, reference.floor_z)
        rows.append({'condition': REAL, 'source': what, 'label': label, 'seconds': None,
                     'pose_mm': float(np.median(distance)),
                     'speed_ratio': limb_speed(query, data.fps) / reference.speed[label],
                     'pelvis_ratio': float(np.median(query[..., 0, 2])) / reference.pelvis_height[label],
                     'seam_ratio': None, 'seam_continuity': None,
                     'energy_ratio': motion_energy(query, data.fps) / reference.energy[label],
                     'foot_depth_mean_mm': float(depth.mean()),
                     'foot_depth_max_mm': float(depth.max()), 'recognizer_ratio': None})
    return rows


class ReplayPredictor(MotionPredictor):
    """Real motion behind the predictor interface: the reference for the served path's targets.

    Each horizon is real playback. Where the seed ends on a frame this replay
    returned (the Synthesizer fed its own output back), the clip plays on from
    there: a cyclic clip into its next cycle, a one-shot clip looped as the
    motion database loops it (held to ``min_frames``, as training windows pad
    short clips, then cross-faded into itself again). Otherwise (a stored seed,
    a switch to another label) it starts from the real frame of the asked
    label that best matches the seed's last two frames (pose and velocity,
    :meth:`MotionDatabase.nearest_indices`), placed at the seed's root and
    heading. Stored seed windows are the clips' first seconds. Rolled out
    through the Synthesizer, it shows what real motion scores on every quantity
    (seams included). Within a held pose the played frame is ambiguous; the
    replay then plays on from the hold's last returned frame.
    """

    name = 'real_replay'
    #: returned frames remembered for playing on (oldest forgotten first)
    MEMORY_FRAMES = 1 << 16

    def __init__(self, clips, fps: float = 30.0, seed_frames: int = 30, future_frames: int = 30,
                 min_frames: int = 0):
        from collections import OrderedDict

        from motion_synth_node.data.timeline import resample
        from motion_synth_node.motion_matching import MotionDatabase
        from motion_synth_node.synthesizer import clip_seed_windows

        clips = [resample(clip, fps) for clip in clips]
        labels = sorted({clip.label for clip in clips})
        self.database = MotionDatabase.from_clips(clips, labels, fps, seed_frames, future_frames, min_frames)
        self._playing: OrderedDict = OrderedDict()      # (label, frame bytes) -> database frame index
        super().__init__(clips[0].skeleton, labels, fps, seed_frames, future_frames,
                         clip_seed_windows(clips, fps, seed_frames))

    def predict(self, seed, control, generator=None):
        """Return (B, T_f, J, 3): real playback after each seed's end under its strongest label."""
        seed, control = self.check_inputs(seed, control)
        database, futures = self.database, []
        for window, weights in zip(seed, control, strict=True):
            label = self.label_names[int(np.argmax(weights))]
            index = self._playing.get((label, window[-1].astype(np.float32).tobytes()))
            if index is None:
                index = int(database.nearest_indices(label, window[None, -2:])[0])
            future = database.windows(np.array([index]), window[None, -1], self.future_frames)[0]
            future = future[self.seed_frames:]                                       # (T_f, J, 3)
            for step, frame in enumerate(future, start=1):
                self._playing[(label, frame.tobytes())] = database.advance(index, step)
            while len(self._playing) > self.MEMORY_FRAMES:
                self._playing.popitem(last=False)
            futures.append(future)
        return np.stack(futures).astype(np.float32)


# -- served rollouts ---------------------------------------------------------------------------------
@dataclass
class Plan:
    """One served stream: from ``source``'s stored seed, ``lead_s`` seconds under it, then ``label``."""

    condition: str
    source: str
    label: str
    lead_s: float           # rounded to whole served horizons of the synthesizer that rolls it out
    lengths: tuple = ()     # rollout lengths (s) measured


def plans_for(labels, config: RealismConfig) -> list[Plan]:
    """Own-seed plans for every label, switch plans from ``switch_from``, then the rest of the matrix.

    Own seeds are measured at ``seconds``; switches from ``switch_from`` (the
    sources the data has) at ``switch_seconds`` (default ``seconds``); switches
    from every other label (the L x L matrix) at ``matrix_seconds``; a switch
    comes ``switch_lead_s`` after the source's seed.
    """
    own = tuple(float(s) for s in config.seconds)
    switch = own if config.switch_seconds is None else tuple(float(s) for s in config.switch_seconds)
    sources = labels if config.switch_from == 'all' else [s for s in config.switch_from if s in labels]
    lead = float(config.switch_lead_s)
    plans = [Plan(OWN, label, label, 0.0, own) for label in labels]
    plans += [Plan(SWITCH, source, label, lead, switch)
              for source in sources for label in labels if label != source]
    matrix = tuple(float(s) for s in config.matrix_seconds)
    if matrix and config.switch_from != 'all':
        plans += [Plan(SWITCH, source, label, lead, matrix)
                  for source in labels if source not in sources for label in labels if label != source]
    return plans


def plan_key(plan: Plan) -> int:
    """Return the stable key (CRC-32 of condition, source, label and lead) of a plan's noise generator."""
    return zlib.crc32(f'{plan.condition}|{plan.source}|{plan.label}|{plan.lead_s:g}'.encode())


def served_rollouts(predictor, plans: list[Plan], seconds: float, options: dict,
                    random_seed: int = 0) -> tuple[np.ndarray, int]:
    """Roll every plan out through the served path; return frames (N, F, J, 3) from the switch on, and H.

    Plans with the same lead-in share one :class:`Synthesizer` (one stream
    each, batched; each draws the network's noise from a generator keyed by
    its plan, :func:`plan_key`, so a row does not depend on the plans beside
    it): every stream restarts from its source label's stored seed window,
    runs ``lead_s`` under it (in whole horizons of H frames, the
    synthesizer's own), then ``set_label`` switches it (lead 0: before the
    first horizon); frames before the switch are dropped. F = the whole
    horizons covering ``seconds``. Raises ConfigError on Synthesizer options it
    does not take.
    """
    from motion_synth_node.synthesizer import Synthesizer

    frames, horizon = [None] * len(plans), 0
    for lead_s in sorted({plan.lead_s for plan in plans}):
        members = [i for i, plan in enumerate(plans) if plan.lead_s == lead_s]
        keys = [plan_key(plans[index]) for index in members]       # a row's noise: its plan's alone
        try:
            synthesizer = Synthesizer(predictor, num_streams=len(members), random_seed=random_seed,
                                      stream_keys=keys, **options)
        except TypeError as error:
            raise ConfigError(f'realism synthesizer_options {options}: {error}') from None
        horizon = synthesizer.horizon_frames
        lead = int(round(lead_s * synthesizer.fps / horizon))
        steps = int(np.ceil(seconds * synthesizer.fps / horizon))
        for stream, index in enumerate(members):
            synthesizer.set_label(plans[index].source, stream=stream)
            synthesizer.reset(stream=stream)
        outputs = []
        for step in range(lead + steps):
            if step == lead:
                for stream, index in enumerate(members):
                    synthesizer.set_label(plans[index].label, stream=stream)
                    if lead == 0:
                        # a switch at the start: from the source's stored window, which the guards take
                        # for a switch as well
                        synthesizer.reset(stream=stream, seed_label=plans[index].source)
            horizon_frames = synthesizer.next_horizon(now=0.0).frames          # (N', H, J, 3)
            if step >= lead:
                outputs.append(horizon_frames)
        generated = np.concatenate(outputs, axis=1)
        for stream, index in enumerate(members):
            frames[index] = generated[stream]
    return np.stack(frames), horizon


def measure(frames: np.ndarray, horizon: int, label: str, start: int, stop: int,
            reference: RealismReference, recognizer, distances: np.ndarray, stride: int, fps: float) -> dict:
    """Return the quantities of frames[start:stop] of a stream (F, J, 3); distances (F,): nearest-pose mm."""
    part = frames[start:stop]
    seams = np.arange(horizon, stop, horizon)            # first frames of horizons (seam: frame s-1 -> s)
    seams = seams[seams >= start]

    def steps(at):                                       # (n,) mean joint step, frame at - 1 -> at
        return np.linalg.norm(frames[at] - frames[at - 1], axis=-1).mean(-1)

    seam = steps(seams).mean() / reference.step[label] if seams.size else float('nan')
    inner = seams[(seams >= 2) & (seams + 1 < len(frames))]             # seams with a step on both sides
    around = 0.5 * (steps(inner - 1) + steps(inner + 1)).mean() if inner.size else 0.0
    continuity = steps(inner).mean() / around if around > 0 else float('nan')
    depth = foot_depth_mm(part, reference.feet, reference.floor_z)
    recognizer_ratio = accuracy = float('nan')
    if recognizer is not None and stop - start >= recognizer.window_frames:
        predicted = recognizer.predict_sequence(part[None], stride)[0]
        accuracy = float(np.mean(predicted == recognizer.label_names.index(label)))
        real = reference.recognizer_real.get(label)
        recognizer_ratio = accuracy / real if real else float('nan')
    return {'pose_mm': float(np.median(distances[start:stop])),
            'speed_ratio': limb_speed(part, fps) / reference.speed[label],
            'pelvis_ratio': float(np.median(part[:, 0, 2])) / reference.pelvis_height[label],
            'seam_ratio': float(seam), 'seam_continuity': float(continuity),
            'energy_ratio': motion_energy(part, fps) / reference.energy[label],
            'foot_depth_mean_mm': float(depth.mean()),
            'foot_depth_max_mm': float(depth.max()), 'recognizer_accuracy': accuracy,
            'recognizer_ratio': recognizer_ratio}


def evaluate_realism(predictor, reference: RealismReference, recognizer, config: RealismConfig,
                     random_seed: int = 0, fallback_seeds: dict | None = None) -> dict:
    """Return {variant: rows} for the predictor, one row per plan and rollout length; see the module doc.

    ``fallback_seeds`` (label -> (T_s, J, 3) real window) stands in for the
    stored seed windows a predictor lacks (a shallow copy gets them; the
    caller's predictor is untouched).
    """
    missing = {label: window for label, window in (fallback_seeds or {}).items()
               if label not in predictor.seed_windows}
    if missing:
        predictor = copy.copy(predictor)
        predictor.seed_windows = {**missing, **predictor.seed_windows}
    labels = [label for label in predictor.label_names if label in reference.speed]
    plans = plans_for(labels, config)
    results = {}
    for variant, options in config.variant_options().items():
        rows = []
        for lengths in sorted({plan.lengths for plan in plans}, key=max):
            chosen = [plan for plan in plans if plan.lengths == lengths]
            frames, horizon = served_rollouts(predictor, chosen, max(lengths), options, random_seed)
            for stream, plan in enumerate(chosen):
                distances, _ = reference.bank.nearest(plan.label, frames[stream])
                for seconds in lengths:
                    stop = min(frames.shape[1], int(round(seconds * predictor.fps)))
                    values = measure(frames[stream], horizon, plan.label, stop // 2, stop, reference,
                                     recognizer, distances, config.recognizer_stride, predictor.fps)
                    row = {'condition': plan.condition, 'source': plan.source, 'label': plan.label,
                           'seconds': seconds, **values}
                    row['pass'] = passes(row, config.targets)
                    rows.append(row)
        results[variant] = rows
    return results


# -- verdicts and summaries --------------------------------------------------------------------------
#: bounds are inclusive to float rounding: 3 of 4 windows against 5 of 6 is a recogniser ratio of 0.9
BOUND_SLACK = 1e-9


def passes(row: dict, targets: dict) -> bool:
    """Whether every targeted quantity of ``row`` is finite and inside its [low, high] bounds."""
    for key, (low, high) in targets.items():
        value = row.get(key)
        if value is None or not np.isfinite(value):
            return False
        if (low is not None and value < low - BOUND_SLACK) or \
                (high is not None and value > high + BOUND_SLACK):
            return False
    return True


def within_first_bound(row: dict) -> bool:
    """Whether a row is within 150 mm at a speed ratio of 0.6-1.5 (the issue's first measurement).

    A row averaged over training seeds (:func:`aggregate_rows`) carries the answer of every seed.
    """
    if 'first_bound' in row:
        return bool(row['first_bound'])
    pose, speed = row.get('pose_mm'), row.get('speed_ratio')
    return pose is not None and speed is not None and bool(pose <= 150 and 0.6 <= speed <= 1.5)


def summary_metrics(results: dict, config: RealismConfig) -> dict:
    """Return scalar metrics for results.csv: per variant, condition and length, medians and pass rates.

    Keys ``realism_<quantity>_<condition>@<s>s`` for the served variant,
    ``realism[<variant>]_...`` for the others; ``..._pass_...`` is the fraction
    of rows meeting every target, ``..._issue_ok_...`` the fraction within
    150 mm at a speed ratio of 0.6-1.5 (the issue's first measurement).
    """
    metrics = {}
    for variant, rows in results.items():
        prefix = 'realism' if variant == 'served' else f'realism[{variant}]'
        for condition in (OWN, SWITCH):
            for seconds in config.lengths(condition):
                chosen = [r for r in rows if r['condition'] == condition and r['seconds'] == seconds]
                if not chosen:
                    continue
                tag = f'{condition}@{float(seconds):g}s'
                for key in ('pose_mm', 'speed_ratio', 'pelvis_ratio', 'seam_ratio', 'seam_continuity',
                            'energy_ratio', 'recognizer_ratio'):
                    values = np.array([r[key] for r in chosen], dtype=np.float64)
                    values = values[np.isfinite(values)]
                    metrics[f'{prefix}_{key}_{tag}'] = float(np.median(values)) if values.size else math.nan
                metrics[f'{prefix}_foot_depth_max_mm_{tag}'] = max(r['foot_depth_max_mm'] for r in chosen)
                metrics[f'{prefix}_pass_{tag}'] = float(np.mean([r['pass'] for r in chosen]))
                metrics[f'{prefix}_issue_ok_{tag}'] = float(np.mean([within_first_bound(r) for r in chosen]))
    return metrics


def aggregate_rows(members: list) -> dict:
    """Average the realism rows of several runs (training seeds) of one group: {variant: rows}."""
    members = [m for m in members if m]
    if not members:
        return {}
    merged = {}
    for variant in members[0]:
        table = {}
        for result in members:
            for row in result.get(variant, []):
                key = (row['condition'], row['source'], row['label'], row['seconds'])
                table.setdefault(key, []).append(row)
        rows = []
        for (condition, source, label, seconds), group in table.items():
            row = {'condition': condition, 'source': source, 'label': label, 'seconds': seconds,
                   'runs': len(group)}
            for key in (*QUANTITIES, 'recognizer_accuracy'):
                values = np.array([r.get(key) if r.get(key) is not None else np.nan for r in group], float)
                finite = values[np.isfinite(values)]
                row[key] = float(finite.mean()) if finite.size else None
            row['pass_runs'] = int(sum(bool(r.get('pass')) for r in group))
            row['pass'] = row['pass_runs'] == len(group)                      # in every seed, as below
            row['first_bound'] = all(within_first_bound(r) for r in group)
            rows.append(row)
        merged[variant] = rows
    return merged
