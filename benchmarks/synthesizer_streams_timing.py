"""CPU cost of N streams in the ROS-free synthesizer: one guarded horizon and one played output frame.

    .venv/bin/python benchmarks/synthesizer_streams_timing.py [--streams 100] [--horizons 10]
        [--frames 200] [--out FILE.json]

The shipped model (traced, one torch thread, guards on, as the node runs it)
with N streams of the default label: ``Synthesizer.next_horizon`` timed over
``--horizons`` calls after 3 warm-up calls (its batched inference reported
apart), and ``Playback.next_frame`` (what the node's frame thread samples for
all N streams every output frame) over ``--frames`` calls. Measures the
process's own CPU work only, not a ROS stream (benchmarks/node_many_streams.py
does that from a listener process). Run it on a ``git worktree`` of another
revision with ``PYTHONPATH=WORKTREE`` (from outside the checkout) to compare.
"""
import argparse
import time
from pathlib import Path

import bench_io
import numpy as np

import motion_synth_node
from motion_synth_node.playback import Playback
from motion_synth_node.synthesizer import Synthesizer, load_synthesis_predictor


def spread(seconds) -> dict:
    ms = np.asarray(seconds) * 1e3
    return {'p50': round(float(np.percentile(ms, 50)), 2), 'p90': round(float(np.percentile(ms, 90)), 2),
            'max': round(float(ms.max()), 2)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--streams', type=int, default=100)
    parser.add_argument('--horizons', type=int, default=10)
    parser.add_argument('--frames', type=int, default=200)
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    predictor = load_synthesis_predictor('', 'cpu', 1)
    predictor.trace()
    synthesizer = Synthesizer(predictor, num_streams=args.streams)
    for _ in range(3):
        synthesizer.next_horizon()
    horizon_s, inference_s = [], []
    for _ in range(args.horizons):
        start = time.perf_counter()
        horizon = synthesizer.next_horizon()
        horizon_s.append(time.perf_counter() - start)
        inference_s.append(horizon.inference_s)
    playback = Playback(synthesizer.fps, 30.0)
    playback.append(horizon.frames)
    frame_s = []
    for _ in range(args.frames):
        if playback.remaining_s < 0.5:
            playback.append(synthesizer.next_horizon().frames)
        start = time.perf_counter()
        playback.next_frame()
        frame_s.append(time.perf_counter() - start)
    results = {'command': bench_io.command('synthesizer_streams_timing.py'),
               'code': str(Path(motion_synth_node.__file__).parent),
               'machine': bench_io.machine(), 'streams': args.streams,
               'next_horizon_ms': spread(horizon_s), 'of_which_inference_ms': spread(inference_s),
               'next_frame_ms': spread(frame_s)}
    bench_io.emit(results, args.out)


if __name__ == '__main__':
    main()
