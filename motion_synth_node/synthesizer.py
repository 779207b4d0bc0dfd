"""Real-time roll-out around a MotionPredictor: streams, control, run-time guards (ROS-free).

The :class:`Synthesizer` keeps, for each of N streams (skeletons), a ring
buffer of real seed frames with their stamps, the current control (a label or
a soft vector of label weights) and the history of its own output. Each call
of :meth:`Synthesizer.next_horizon` builds one seed window per stream — the
latest second of real input while it is fresh and a whole seed window of it has
arrived since the track (re)started, its own output otherwise, the predictor's
stored seed window before anything else — and runs every stream in ONE batched
``predict`` call. Outputs stay in the frame of their seed.

Run-time motion-matching guards (on by default where the model carries a
motion-matching database, see :mod:`motion_synth_node.motion_matching`): after
a label switch, and whenever a horizon of its own roll-out drifts from real
motion of the label (nearest-pose distance or limb speed out of bounds), a
stream is seeded from the nearest real window of the label, placed at the
current root position and heading, and eased in from where the output is.
Every horizon not seeded from input is eased in from the constant-velocity
continuation of the previous output (the seam keeps its speed). With
``motion_matching=False`` the synthesizer serves the bare network.

Each stream's real input is kept by a :class:`~motion_synth_node.seed_buffer.SeedBuffer`;
:class:`~motion_synth_node.playback.Playback` turns horizons (at the model's fps) into a steady
stream of frames at the output fps.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from motion_synth_node.data.timeline import MAX_JOINT_SPEED_M_S, constant_velocity_next
from motion_synth_node.evaluation.realism import limb_speeds
from motion_synth_node.predictor import MotionPredictor
from motion_synth_node.seed_buffer import InputRejected, SeedBuffer

# Where a stream's seed window came from.
SOURCE_INPUT = 'input'            # the latest second of real input
SOURCE_FEEDBACK = 'feedback'      # the synthesizer's own previous output
SOURCE_STORED = 'stored_seed'     # the predictor's stored real seed window (nothing else yet)
SOURCE_MATCHED = 'matched'        # the nearest real window of the label (motion-matching guard)
SOURCE_REAL = 'real_motion'       # no prediction: the real continuation of that window (last resort)
ANCHOR_SWITCH = 'switch'          # why a stream was re-anchored on real motion: a label switch ...
ANCHOR_DRIFT = 'drift'            # ... or its own roll-out drifted from real motion of the label
PREFERRED_LABEL = 'walk'          # the default label where a model has it
#: the node's defaults for when a horizon is made and how long an input-seeded and a re-anchored one ease in
#: (its parameters ``generation_lead_s``, ``blend_s`` and ``match_blend_s``; here for the ROS-free code that
#: must agree with the node)
GENERATION_LEAD_S = 0.25
BLEND_S = 0.3
MATCH_BLEND_S = 0.5


def stream_generator(random_seed: int, stream: int, device='cpu'):
    """Return the torch.Generator of stream ``stream`` under ``random_seed`` (any int), one per stream."""
    import torch

    entropy = [int(random_seed) % 2**64, int(stream)]                   # SeedSequence takes no negatives
    state = np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint64)[0]
    return torch.Generator(device=device).manual_seed(int(state))


@dataclass
class Horizon:
    """One generated horizon for all streams.

    Attributes:
        frames: (N, H, J, 3) metres, each stream in its seed's frame, at the model fps.
        sources: N seed sources (SOURCE_INPUT, SOURCE_FEEDBACK or SOURCE_STORED).
        controls: (N, L) the label weights used.
        labels: N label names, or None for a blended control.
        seeds: (N, T_s, J, 3) the seed windows given to the predictor.
        inference_s: wall time of the batched predict call.
        skipped: N prediction frames skipped to compensate latency (input streams).
        anchors: N reasons a stream was seeded from matched real motion (ANCHOR_SWITCH,
            ANCHOR_DRIFT) or None.

    """

    frames: np.ndarray
    sources: tuple[str, ...]
    controls: np.ndarray
    labels: tuple[str | None, ...]
    seeds: np.ndarray
    inference_s: float
    skipped: tuple[int, ...] = ()
    streams: tuple[int, ...] = ()     # the stream of each row of ``frames`` (receding re-plans); () = all
    anchors: tuple[str | None, ...] = ()


class _Stream:
    def __init__(self, seeds: SeedBuffer, control: np.ndarray, label: str | None):
        self.seeds = seeds
        self.control = control
        self.label = label
        self.history = None           # (T_s, J, 3) latest output (or the stored seed window)
        self.started = False          # has any horizon been generated yet
        self.planned_input = None     # receive time of the newest seed a re-plan has used
        self.generated_label = None   # label the history was made under (a change is a switch)
        self.anchors = {ANCHOR_SWITCH: 0, ANCHOR_DRIFT: 0, SOURCE_REAL: 0}   # re-anchorings, by reason
        self.match_index = -1         # database frame of the latest matched window (or real playback)
        self.source = SOURCE_STORED   # where the latest horizon came from


class Synthesizer:
    """Seeded, controllable, autoregressive roll-out of a predictor for N streams.

    Thread-safe: seeds and controls may arrive from other threads while
    :meth:`next_horizon` runs (the predictor runs outside the lock).
    """

    def __init__(self, predictor: MotionPredictor, num_streams: int = 1, horizon_frames: int | None = None,
                 seed_timeout_s: float = 0.5, default_label: str | None = None,
                 max_abs_position_m: float = 100.0, max_joint_speed_m_s: float = MAX_JOINT_SPEED_M_S,
                 blend_frames: int | None = None, max_blend_m: float = 2.0,
                 clock=time.monotonic, generator=None, random_seed: int | None = None,
                 motion_matching: bool = True, match_on_switch: bool = True,
                 max_pose_distance_m: float = 0.045, speed_tolerance: float = 0.25,
                 match_blend_frames: int | None = None, seam_blend: bool = True, real_fallback: bool = True,
                 stream_keys=None):
        """Wrap ``predictor``.

        Args:
            predictor: any MotionPredictor (metres in, metres out, same frame).
            num_streams: N skeletons served by one batched predict call.
            horizon_frames: H frames of each prediction used (1..T_f; default T_f); the
                next horizon starts where these end.
            seed_timeout_s: real input older than this (by receive time) is stale and
                the synthesizer continues from its own output. Fresh input seeds a
                horizon only once a whole seed window (T_s frames at the model fps) of
                it has arrived since its track (re)started; until then the roll-out
                continues from its own output, never from a half-frozen window.
            default_label: initial label of every stream (default: ``walk`` if the model
                has it, else its first label with a stored seed window).
            max_abs_position_m: seed coordinates beyond this are rejected.
            max_joint_speed_m_s: a seed frame whose joints moved faster than this
                since the previous one starts a new seed track (the buffer restarts).
            blend_frames: when a horizon seeded from real input does not start where the
                previous output ended, its first frames take the difference out gradually
                over this many frames (0 = off), so the motion stays continuous (default: the
                node's ``blend_s``, :data:`BLEND_S`, at the model fps).
            max_blend_m: a larger difference (any joint) is a real jump: not blended.
            clock: monotonic clock (s) for freshness, injectable for tests.
            generator: optional torch.Generator passed to ``predict``, shared by all
                streams (a stream's noise then depends on what the others draw).
            random_seed: if given (and no ``generator``), each stream draws the model's
                noise from its own torch.Generator (:func:`stream_generator`): a
                stream's output is reproducible and the same whatever the other
                streams do.
            stream_keys: N non-negative ints naming the streams' generators (default
                0 .. N-1): stream k draws from ``stream_generator(random_seed,
                stream_keys[k])``, so a stream keeps its noise whatever is batched beside it.
            motion_matching: run-time guards on (where the predictor has a ``motion_db``);
                False serves the bare network.
            match_on_switch: guard: after a label switch, seed from the nearest real window
                of the new label.
            max_pose_distance_m: guard: a horizon of the own roll-out whose median
                nearest-pose distance to the label's real poses exceeds this has drifted
                (0 = never by pose).
            speed_tolerance: guard: a horizon whose limb speed is off the label's mean real
                limb speed by more than this fraction has drifted (0 = never by speed).
            match_blend_frames: frames over which a horizon seeded from matched real motion
                is eased in from the output's constant-velocity continuation (default: the
                node's ``match_blend_s``, :data:`MATCH_BLEND_S`, at the model fps).
            seam_blend: guard: ease every horizon continuing the own output in from the
                constant-velocity continuation over ``blend_frames`` (the seam keeps its speed);
                like every guard, only with the guards active (a model with a database).
            real_fallback: guard: where the prediction from a matched real window drifts
                too, play that window's real continuation instead (motion matching proper).

        """
        if num_streams < 1:
            raise ValueError(f'num_streams must be >= 1, got {num_streams}')
        if not predictor.seed_windows:
            raise ValueError(f'predictor {predictor.name!r} has no stored seed windows to start from')
        horizon_frames = predictor.future_frames if horizon_frames is None else int(horizon_frames)
        if not 1 <= horizon_frames <= predictor.future_frames:
            raise ValueError(f'horizon_frames must be in 1..{predictor.future_frames} (the model predicts '
                             f'{predictor.future_frames} frames), got {horizon_frames}')
        if seed_timeout_s <= 0:
            raise ValueError(f'seed_timeout_s must be > 0, got {seed_timeout_s}')
        self.predictor = predictor
        self.horizon_frames = horizon_frames
        self.seed_timeout_s = float(seed_timeout_s)
        if blend_frames is None:
            blend_frames = round(BLEND_S * predictor.fps)
        self.blend_frames = max(0, min(int(blend_frames), horizon_frames))
        self.max_blend_m = float(max_blend_m)
        if max_pose_distance_m < 0 or speed_tolerance < 0:
            raise ValueError('max_pose_distance_m and speed_tolerance must be >= 0')
        self.motion_db = getattr(predictor, 'motion_db', None) if motion_matching else None
        self.match_on_switch = bool(match_on_switch)
        self.max_pose_distance_m = float(max_pose_distance_m)
        self.speed_tolerance = float(speed_tolerance)
        if match_blend_frames is None:
            match_blend_frames = round(MATCH_BLEND_S * predictor.fps)
        self.match_blend_frames = max(0, min(int(match_blend_frames), horizon_frames))
        self.seam_blend = bool(seam_blend) and self.motion_db is not None   # part of the guards
        self.real_fallback = bool(real_fallback)
        self.clock = clock
        self.generator = generator
        keys = list(range(num_streams)) if stream_keys is None else [int(key) for key in stream_keys]
        if len(keys) != num_streams or min(keys) < 0:
            raise ValueError(f'stream_keys must be {num_streams} non-negative ints, got {stream_keys!r}')
        self._stream_generators = None if generator is not None or random_seed is None else [
            stream_generator(random_seed, key, getattr(predictor, 'device', 'cpu')) for key in keys]
        self._lock = threading.Lock()
        if default_label is None:
            default_label = PREFERRED_LABEL if PREFERRED_LABEL in predictor.seed_windows else next(
                label for label in predictor.label_names if label in predictor.seed_windows)
        control = self._label_control(default_label)
        self.default_label = default_label
        span_s = (predictor.seed_frames + 1) / predictor.fps
        joints = predictor.skeleton.num_joints
        self._streams = [
            _Stream(SeedBuffer(joints, span_s, self.seed_timeout_s, max_abs_position_m, max_joint_speed_m_s,
                               min_step_s=1.0 / predictor.fps),
                    control.copy(), default_label)
            for _ in range(num_streams)]
        for state in self._streams:
            self._start_from_stored(state, default_label)              # history, generated_label

    # -- properties ---------------------------------------------------------------------------------
    @property
    def num_streams(self) -> int:
        """Number of streams N."""
        return len(self._streams)

    @property
    def label_names(self) -> list[str]:
        """The predictor's L labels."""
        return self.predictor.label_names

    @property
    def fps(self) -> float:
        """Frame rate of every horizon (the model's)."""
        return self.predictor.fps

    @property
    def horizon_s(self) -> float:
        """Duration of one horizon in seconds."""
        return self.horizon_frames / self.predictor.fps

    # -- input --------------------------------------------------------------------------------------
    def push_seed(self, positions, stamp: float, stream: int = 0, received: float | None = None):
        """Add a real frame (J, 3) metres stamped ``stamp`` seconds; InputRejected says why not."""
        state = self._stream(stream)
        received = self.clock() if received is None else received
        with self._lock:
            state.seeds.push(positions, stamp, received)

    def set_label(self, label: str, stream: int | None = None):
        """Switch to ``label`` from the next horizon on; InputRejected lists the valid labels."""
        control = self._label_control(label)
        with self._lock:
            for state in self._targets(stream):
                state.control, state.label = control.copy(), label
                self._restart_stored(state)

    def set_control(self, weights, stream: int | None = None):
        """Blend labels with (L,) non-negative weights (normalised to sum 1) from the next horizon on.

        The network gets the blend; the guards keep the motion near real motion of its heaviest label
        (the first of equal ones): a blend it was not trained on would otherwise drift unguarded.
        """
        try:
            vector = np.asarray(weights, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InputRejected('bad_control', 'control vector is not numeric') from None
        count = self.predictor.num_labels
        if vector.size != count:
            raise InputRejected('bad_control', f'control vector has {vector.size} weights; expected {count} '
                                              f'(one per label: {", ".join(self.label_names)})')
        if not np.all(np.isfinite(vector)) or np.any(vector < 0) or vector.sum() <= 0:
            raise InputRejected('bad_control', 'control weights must be finite, >= 0 and not all zero')
        vector = (vector / vector.sum()).astype(np.float32)
        hot = np.flatnonzero(vector > 1.0 - 1e-6)
        label = self.label_names[hot[0]] if hot.size == 1 else None
        with self._lock:
            for state in self._targets(stream):
                state.control, state.label = vector.copy(), label
                self._restart_stored(state)

    def control(self, stream: int = 0) -> np.ndarray:
        """Return the (L,) control the next horizon of ``stream`` uses."""
        with self._lock:
            return self._stream(stream).control.copy()

    def label(self, stream: int = 0) -> str | None:
        """Return the current label of ``stream``, or None for a blend."""
        with self._lock:
            return self._stream(stream).label

    @property
    def guards_active(self) -> bool:
        """Whether the motion-matching guards run (switched on and the model has a database)."""
        return self.motion_db is not None

    def anchor_counts(self, stream: int = 0) -> dict[str, int]:
        """Return how often ``stream`` was re-anchored on real motion, by reason.

        Keys: after a switch, on drift, and horizons that played real motion (the fallback).
        """
        with self._lock:
            return dict(self._stream(stream).anchors)

    def seed_restarts(self, stream: int = 0) -> int:
        """Return how often a gap or a jump restarted the seed buffer of ``stream``."""
        with self._lock:
            return self._stream(stream).seeds.restarts

    def seed_is_fresh(self, stream: int = 0, now: float | None = None) -> bool:
        """Whether ``stream`` has real input received within ``seed_timeout_s``."""
        now = self.clock() if now is None else now
        with self._lock:
            return self._is_fresh(self._stream(stream), now)

    def seed_is_ready(self, stream: int = 0, now: float | None = None) -> bool:
        """Whether the next horizon of ``stream`` is seeded from real input (fresh, a whole window of it)."""
        now = self.clock() if now is None else now
        with self._lock:
            return self._has_input_window(self._stream(stream), now)

    def reset(self, stream: int | None = None, seed_label: str | None = None):
        """Forget input and output: restart from a stored seed window, under the current label.

        The window of ``seed_label``, default the current label's (a blend's: its heaviest label's).
        """
        if seed_label is not None:
            self._label_control(seed_label)                          # InputRejected for an unknown one
        with self._lock:
            for state in self._targets(stream):
                state.seeds.clear()
                self._start_from_stored(state, seed_label or self._guard_label(state))
                state.started = False

    # -- generation ---------------------------------------------------------------------------------
    def next_horizon(self, now: float | None = None, play_at: float | None = None) -> Horizon:
        """Generate the next H frames of every stream in one batched predict call.

        Args:
            now: the clock's time (default: ``clock()``), for input freshness.
            play_at: when (same clock) the first frame will be shown. For a stream
                seeded from real input, prediction frames for moments already past
                by then are skipped (as far as the model's T_f - H spare frames
                allow), so the output shows the predicted present, not the past.

        """
        now = self.clock() if now is None else now
        predictor = self.predictor
        spare = predictor.future_frames - self.horizon_frames
        with self._lock:
            skips = [0] * self.num_streams
            if play_at is not None and spare:
                for index, state in enumerate(self._streams):
                    if self._has_input_window(state, now):
                        late = int(round((play_at - state.seeds.latest_received) * predictor.fps)) - 1
                        skips[index] = min(max(late, 0), spare)
            seeds, sources = [], []
            previous = np.stack([state.history[-2:] for state in self._streams])   # (N, 2, J, 3) output end
            for state in self._streams:
                if self._has_input_window(state, now):
                    seeds.append(state.seeds.window(predictor.seed_frames, predictor.fps))
                    sources.append(SOURCE_INPUT)
                else:
                    seeds.append(state.history)
                    sources.append(SOURCE_FEEDBACK if state.started else SOURCE_STORED)
            anchors = self._switch_anchors(sources)
            switched = [index for index, reason in enumerate(anchors) if reason is not None]
            if switched:
                matched = self._matched_seeds([self._streams[index] for index in switched])
                for row, index in enumerate(switched):
                    seeds[index], sources[index] = matched[row], SOURCE_MATCHED
            seed = np.stack(seeds).astype(np.float32)                   # (N, T_s, J, 3)
            controls = np.stack([state.control for state in self._streams])   # (N, L)
            labels = tuple(state.label for state in self._streams)
            guarded = tuple(self._guard_label(state) for state in self._streams)
        start = time.perf_counter()
        future = self._predict(seed, controls, range(self.num_streams))
        inference_s = time.perf_counter() - start
        frames = np.stack([future[index, skip:skip + self.horizon_frames]
                           for index, skip in enumerate(skips)])                 # (N, H, J, 3)
        elapsed, playing_on = self._reanchor_drifted(seed, controls, future, frames, sources, anchors,
                                                     guarded)
        inference_s += elapsed
        for index, source in enumerate(sources):
            if self._streams[index].started and index not in playing_on:   # real playback needs no easing
                self._blend(frames[index], previous[index], self._seam_blend_frames(source))
        with self._lock:
            for index, state in enumerate(self._streams):
                timeline = np.concatenate([seed[index], future[index, :skips[index]], frames[index]], axis=0)
                state.history = timeline[-predictor.seed_frames:].copy()
                state.started = True
                state.generated_label = guarded[index]
                state.source = sources[index]
                if anchors[index] is not None:
                    state.anchors[anchors[index]] += 1
                if sources[index] == SOURCE_REAL:
                    state.anchors[SOURCE_REAL] += 1
        return Horizon(frames=frames, sources=tuple(sources), controls=controls, labels=labels,
                       seeds=seed, inference_s=inference_s, skipped=tuple(skips), anchors=tuple(anchors))

    # -- motion-matching guards ---------------------------------------------------------------------
    def _predict(self, seed: np.ndarray, controls: np.ndarray, streams) -> np.ndarray:
        """One batched predict call: seed (n, T_s, J, 3), controls (n, L) of ``streams`` -> (n, T_f, J, 3)."""
        predictor = self.predictor
        generator = self.generator if self._stream_generators is None else [
            self._stream_generators[index] for index in streams]
        future = np.asarray(predictor.predict(seed, controls, generator=generator), dtype=np.float32)
        expected = (seed.shape[0], predictor.future_frames, predictor.skeleton.num_joints, 3)
        if future.shape != expected:
            raise RuntimeError(f'predictor {predictor.name!r} returned {future.shape}, expected {expected}')
        return future

    def _restart_stored(self, state: _Stream):
        """Start a stream that has not started yet from the stored seed window of its (heaviest) label."""
        if not state.started:
            self._start_from_stored(state, self._guard_label(state))

    def _start_from_stored(self, state: _Stream, label: str):
        """Put the stored seed window of ``label`` (else the first stored one) in the stream's history.

        The history's label is that window's: where it is not the label the stream
        is guarded to, its first horizon is a switch (the guards seed it from the
        nearest real window of its label).
        """
        stored = label if label in self.predictor.seed_windows else next(iter(self.predictor.seed_windows))
        state.history = self._stored_window(stored)
        state.generated_label = stored

    def _guard_label(self, state: _Stream) -> str:
        """Return the label the guards keep ``state`` near: its label, or its blend's heaviest one."""
        return state.label if state.label is not None else self.label_names[int(np.argmax(state.control))]

    def _guarded(self, state: _Stream) -> bool:
        """Whether the guards may re-anchor ``state``: on, and a label they know."""
        return self.motion_db is not None and self.motion_db.has_label(self._guard_label(state))

    def _switch_anchors(self, sources: list[str]) -> list[str | None]:
        """Per stream: ANCHOR_SWITCH where its history (own roll-out or stored window) has another label."""
        return [ANCHOR_SWITCH if (self.match_on_switch and source in (SOURCE_FEEDBACK, SOURCE_STORED)
                                  and self._guarded(state)
                                  and self._guard_label(state) != state.generated_label) else None
                for state, source in zip(self._streams, sources, strict=True)]

    def _matched_seeds(self, states: list[_Stream]) -> np.ndarray:
        """Return the nearest real window (n, T_s, J, 3) of each stream's guarded label to its output's end.

        Each window is placed on the stream's last output pose; batched per label;
        each stream's match is recorded in ``match_index``.
        """
        seeds = np.empty((len(states), self.predictor.seed_frames, self.predictor.skeleton.num_joints, 3),
                         dtype=np.float32)
        guarded = [self._guard_label(state) for state in states]
        for label in dict.fromkeys(guarded):
            rows = [row for row, name in enumerate(guarded) if name == label]
            recent = np.stack([states[row].history[-2:] for row in rows])                 # (n, 2, J, 3)
            indices = self.motion_db.nearest_indices(label, recent)
            seeds[rows] = self.motion_db.windows(indices, recent[:, -1])
            for row, index in zip(rows, indices, strict=True):
                states[row].match_index = int(index)
        return seeds

    def _drifted(self, labels: list[str], frames: np.ndarray) -> np.ndarray:
        """(n,) bool: whether each horizon frames[i] (H, J, 3) is away from real motion of ``labels[i]``.

        Away: the median nearest-pose distance over ``max_pose_distance_m``, or the
        limb speed outside ``1 +- speed_tolerance`` of the label's real speed.
        Batched per label.
        """
        db, labels = self.motion_db, list(labels)
        drifted = np.zeros(len(labels), dtype=bool)
        for label in dict.fromkeys(labels):
            rows = [row for row, name in enumerate(labels) if name == label]
            if self.max_pose_distance_m > 0:
                distance = np.median(db.pose_distance(label, frames[rows]), axis=-1)               # (n,)
                drifted[rows] |= distance > self.max_pose_distance_m
            if self.speed_tolerance > 0 and frames.shape[1] >= 2:
                ratio = limb_speeds(frames[rows], self.fps) / db.speed[label]
                drifted[rows] |= np.abs(ratio - 1.0) > self.speed_tolerance
        return drifted

    def _reanchor_drifted(self, seed, controls, future, frames, sources, anchors,
                          labels) -> tuple[float, set]:
        """Re-anchor drifted horizons of own-output streams on real motion, in place.

        A drifted horizon is predicted again (one batched call) from the nearest
        real window of its label (``labels``: each stream's guarded label when the
        horizon began; a stream whose label has changed since is left). Where that
        drifts too, or the horizon was already seeded so after a switch, the
        window's real continuation is played (``real_fallback``). Returns the wall
        time of the predict call and the streams whose real playback plays on from
        the previous horizon's last frame (their seam is a real frame step, so no
        easing).
        """
        checked = [index for index, (state, source) in enumerate(zip(self._streams, sources, strict=True))
                   if source in (SOURCE_FEEDBACK, SOURCE_MATCHED) and self._guarded(state)
                   and self._guard_label(state) == labels[index]]
        if not checked:
            return 0.0, set()
        away = self._drifted([labels[index] for index in checked], frames[checked])
        drifted = [index for index, flag in zip(checked, away, strict=True) if flag]
        if not drifted:
            return 0.0, set()
        again_rows = [index for index in drifted if sources[index] == SOURCE_FEEDBACK]
        playing = {index: self._streams[index].match_index for index in drifted   # real playback goes on
                   if self._streams[index].source == SOURCE_REAL and anchors[index] != ANCHOR_SWITCH}
        elapsed = 0.0
        recovered = set()
        if again_rows:
            with self._lock:
                matched = self._matched_seeds([self._streams[index] for index in again_rows])
            start = time.perf_counter()
            again = self._predict(matched, controls[again_rows], again_rows)
            elapsed = time.perf_counter() - start
            for row, index in enumerate(again_rows):
                seed[index], future[index] = matched[row], again[row]
                frames[index] = again[row, :self.horizon_frames]
                sources[index], anchors[index] = SOURCE_MATCHED, ANCHOR_DRIFT
            if self.real_fallback:
                still = self._drifted([labels[index] for index in again_rows], frames[again_rows])
                recovered = {index for index, flag in zip(again_rows, still, strict=True) if not flag}
        fallback = [index for index in drifted if index not in recovered] if self.real_fallback else []
        if fallback:
            for index in fallback:
                if index in playing:
                    self._streams[index].match_index = self.motion_db.advance(playing[index],
                                                                              self.horizon_frames)
            seed_frames = self.predictor.seed_frames
            real = self.motion_db.windows(np.array([self._streams[index].match_index for index in fallback]),
                                          np.stack([self._streams[index].history[-1] for index in fallback]),
                                          self.predictor.future_frames)
            for row, index in enumerate(fallback):
                seed[index], future[index] = real[row, :seed_frames], real[row, seed_frames:]
                frames[index] = future[index, :self.horizon_frames]
                sources[index] = SOURCE_REAL
        return elapsed, {index for index in fallback if index in playing}

    def _seam_blend_frames(self, source: str) -> int:
        """Frames over which a horizon from ``source`` is eased in from the previous output (0 = not)."""
        if source == SOURCE_INPUT:
            return self.blend_frames
        if source in (SOURCE_MATCHED, SOURCE_REAL):
            return self.match_blend_frames
        return self.blend_frames if self.seam_blend and source == SOURCE_FEEDBACK else 0

    # -- receding horizon ---------------------------------------------------------------------------
    def has_new_input(self, stream: int = 0, now: float | None = None) -> bool:
        """Whether ``stream`` has fresh input that no re-plan has used yet."""
        now = self.clock() if now is None else now
        with self._lock:
            return self._has_new_input(self._stream(stream), now)

    def streams_with_new_input(self, now: float | None = None) -> list[int]:
        """Return the streams with fresh input that no re-plan has used yet."""
        now = self.clock() if now is None else now
        with self._lock:
            return [index for index, state in enumerate(self._streams) if self._has_new_input(state, now)]

    def input_age(self, stream: int = 0, now: float | None = None) -> float | None:
        """Seconds since the newest real seed frame of ``stream`` was received (None: none yet)."""
        now = self.clock() if now is None else now
        with self._lock:
            received = self._stream(stream).seeds.latest_received
        return None if received is None else now - received

    def replan(self, now: float | None = None, play_at: float | None = None, streams=None) -> Horizon | None:
        """Re-plan, in one batched predict call, every stream with fresh input that no re-plan has used yet.

        The seed window is the latest second of real input; where the input
        track is younger than a second (it just started or restarted), the
        window is padded in front with the synthesizer's own recent output,
        moved so that it ends on the track's first frame. With ``play_at`` (the clock time at
        which the first frame is shown), prediction frames for moments already
        past are skipped (up to half the model's horizon). Returns the
        prediction from the first frame to play on, ``frames`` (n, F, J, 3)
        with ``streams`` naming the rows, or None when no stream has new input.
        """
        now = self.clock() if now is None else now
        predictor = self.predictor
        fps, seed_frames = predictor.fps, predictor.seed_frames
        with self._lock:
            candidates = range(self.num_streams) if streams is None else streams
            targets = [index for index in candidates if self._has_new_input(self._streams[index], now)]
            if not targets:
                return None
            seeds, skips = [], []
            for index in targets:
                state = self._streams[index]
                seeds.append(self._padded_input_window(state.seeds, state.history))
                late = 0 if play_at is None else int(round((play_at - state.seeds.latest_received) * fps)) - 1
                skips.append(min(max(late, 0), predictor.future_frames // 2))
                state.planned_input = state.seeds.latest_received
            seed = np.stack(seeds).astype(np.float32)                                   # (n, T_s, J, 3)
            controls = np.stack([self._streams[index].control for index in targets])   # (n, L)
            labels = tuple(self._streams[index].label for index in targets)
            guarded = tuple(self._guard_label(self._streams[index]) for index in targets)
        start = time.perf_counter()
        future = self._predict(seed, controls, targets)
        inference_s = time.perf_counter() - start
        length = predictor.future_frames - max(skips)
        frames = np.stack([future[row, skip:skip + length] for row, skip in enumerate(skips)])   # n, F, J, 3
        with self._lock:
            for row, index in enumerate(targets):
                state = self._streams[index]
                timeline = np.concatenate([seed[row], future[row, :skips[row] + length]], axis=0)
                state.history = timeline[-seed_frames:].copy()
                state.started = True
                state.generated_label = guarded[row]    # a switch during live input is no switch later
                state.source = SOURCE_INPUT
        return Horizon(frames=frames, sources=(SOURCE_INPUT,) * len(targets), controls=controls,
                       labels=labels, seeds=seed, inference_s=inference_s, skipped=tuple(skips),
                       streams=tuple(targets))

    def _has_new_input(self, state: _Stream, now: float) -> bool:
        return self._is_fresh(state, now) and state.seeds.latest_received != state.planned_input

    def _padded_input_window(self, buffer: SeedBuffer, pad: np.ndarray) -> np.ndarray:
        """(T_s, J, 3) the input window; times before the track started come from ``pad`` (T_s, J, 3).

        ``pad`` is moved (per joint) to end on the track's first frame, so the
        window joins the node's own recent motion to the new input without a jump.
        """
        fps, frames = self.predictor.fps, self.predictor.seed_frames
        window = buffer.window(frames, fps)
        if buffer.covers(frames, fps):
            return window
        times = buffer.latest_stamp - (frames - 1 - np.arange(frames)) / fps
        before = times < buffer.track_start - 0.5 / fps
        if before.any():
            moved = pad + (buffer.oldest - pad[-1])[None]
            back = np.round((buffer.track_start - times[before]) * fps).astype(int)   # frames before track
            window[before] = moved[np.clip(len(moved) - 1 - back, 0, len(moved) - 1)]
        return window

    # -- helpers ------------------------------------------------------------------------------------
    def _blend(self, frames: np.ndarray, previous: np.ndarray, count: int):
        """Ease (H, J, 3) ``frames`` in over ``count`` frames from the previous output's end (2, J, 3)."""
        if count <= 0:
            return
        expected = constant_velocity_next(previous)               # the previous motion, one frame on
        offset = expected - frames[0]                             # (J, 3)
        if np.linalg.norm(offset, axis=-1).max() > self.max_blend_m:
            return
        weights = 1.0 - np.arange(count, dtype=np.float32) / count   # 1 ... 1/B
        frames[:count] += weights[:, None, None] * offset[None]

    def _label_control(self, label) -> np.ndarray:
        if not isinstance(label, str) or label not in self.predictor.label_names:
            raise InputRejected('unknown_label', f'unknown label {label!r}; valid labels: '
                                                f'{", ".join(self.predictor.label_names)}')
        return self.predictor.label_vector(label)

    def _stored_window(self, label: str) -> np.ndarray:
        windows = self.predictor.seed_windows
        window = windows.get(label)
        if window is None:
            window = windows[next(iter(windows))]
        window = np.asarray(window, dtype=np.float32)
        expected = (self.predictor.seed_frames, self.predictor.skeleton.num_joints, 3)
        if window.shape != expected:
            raise ValueError(f'stored seed window of {label!r} is {window.shape}, expected {expected}')
        return window.copy()

    def _stream(self, stream: int) -> _Stream:
        if not 0 <= stream < len(self._streams):
            raise IndexError(f'stream {stream} out of range 0..{len(self._streams) - 1}')
        return self._streams[stream]

    def _targets(self, stream: int | None) -> list[_Stream]:
        return list(self._streams) if stream is None else [self._stream(stream)]

    def _is_fresh(self, state: _Stream, now: float) -> bool:
        received = state.seeds.latest_received
        return received is not None and len(state.seeds) > 0 and now - received <= self.seed_timeout_s

    def _has_input_window(self, state: _Stream, now: float) -> bool:
        """Fresh input covering a whole seed window since its track (re)started: seed from it."""
        predictor = self.predictor
        return self._is_fresh(state, now) and state.seeds.covers(predictor.seed_frames, predictor.fps)


ZERO_VELOCITY = 'zero_velocity'


def clip_seed_windows(clips, fps: float, seed_frames: int) -> dict[str, np.ndarray]:
    """Return label -> (seed_frames, J, 3): the start of each label's first clip at ``fps``."""
    from motion_synth_node.data.timeline import pad_hold, repeat_cycles, resample

    windows = {}
    for clip in clips:
        if clip.label in windows:
            continue
        clip = pad_hold(repeat_cycles(resample(clip, fps), seed_frames), seed_frames)
        windows[clip.label] = clip.positions[:seed_frames].astype(np.float32)
    return windows


def zero_velocity_predictor(clip_paths=None, fps: float = 30.0, seed_frames: int = 30,
                            future_frames: int = 30) -> MotionPredictor:
    """Return the zero-velocity baseline with labels and seed windows of real clips (default: pybullet's)."""
    from motion_synth_node.data import load_clips, pybullet_clip_paths
    from motion_synth_node.predictor import ZeroVelocityPredictor

    clips = load_clips(clip_paths or pybullet_clip_paths())
    skeleton = clips[0].skeleton
    labels = sorted({clip.label for clip in clips})
    return ZeroVelocityPredictor(skeleton, labels, fps, seed_frames, future_frames,
                                 seed_windows=clip_seed_windows(clips, fps, seed_frames))


def load_synthesis_predictor(checkpoint: str = '', device: str = 'cpu', num_threads: int | None = None):
    """Return the predictor named by ``checkpoint``.

    ``''`` is the shipped default model, ``'zero_velocity'`` the baseline on
    the pybullet clips, ``'zero_velocity:CLIP[,CLIP...]'`` the baseline on
    those clips; anything else is a checkpoint path. CheckpointError /
    MotionDataError explain what is wrong.
    """
    if checkpoint == ZERO_VELOCITY or checkpoint.startswith(ZERO_VELOCITY + ':'):
        paths = [path for path in checkpoint.partition(':')[2].split(',') if path]
        return zero_velocity_predictor(paths or None)
    from motion_synth_node.checkpoint import load_predictor

    return load_predictor(checkpoint or None, device=device, num_threads=num_threads or None)
