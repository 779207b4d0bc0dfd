"""Data layer speed: loading the pybullet clips, a large BVH, and preparing the default dataset.

Run: .venv/bin/python benchmarks/data_loaders.py  (results: benchmarks/data_loaders.md)
"""
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from test_data_bvh import _random_bvh  # noqa: E402  (the test's BVH writer)

from motion_synth_node.data import load_clips  # noqa: E402
from motion_synth_node.data.bvh import load_bvh  # noqa: E402
from motion_synth_node.data.prepared import prepare_dataset  # noqa: E402


def best_of(function, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return min(times), result


def main():
    seconds, clips = best_of(lambda: load_clips(['pybullet']))
    frames = sum(c.num_frames for c in clips)
    print(f'| pybullet clips (20 files, {frames} frames, own FK) | {seconds * 1000:.0f} ms | '
          f'{frames / seconds:,.0f} frames/s |')
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / 'big.bvh'
        text, _, _ = _random_bvh(np.random.default_rng(0), 60, 3000, 120.0, 4.0)
        path.write_text(text)
        seconds, clip = best_of(lambda: load_bvh(path), repeats=2)
        print(f'| BVH, 60 joints x 3000 frames (bvhio parse + numpy FK) | {seconds:.2f} s | '
              f'{clip.num_frames / seconds:,.0f} frames/s |')
    seconds, dataset = best_of(lambda: prepare_dataset('config/data/pybullet.yaml', progress=False))
    windows = sum(len(dataset.split(n)) for n in ('train', 'val', 'test'))
    print(f'| prepare config/data/pybullet.yaml ({windows} windows of 90 frames) | {seconds:.2f} s | |')
    with tempfile.TemporaryDirectory() as folder:
        seconds, _ = best_of(lambda: dataset.save(folder))
        load_seconds, _ = best_of(lambda: type(dataset).load(folder))
        size = (Path(folder) / 'dataset.safetensors').stat().st_size / 1e6
        print(f'| save / load prepared dataset ({size:.1f} MB safetensors) | {seconds * 1000:.0f} / '
              f'{load_seconds * 1000:.0f} ms | |')


if __name__ == '__main__':
    main()
