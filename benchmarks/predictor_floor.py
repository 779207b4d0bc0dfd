"""The floor of each predictor's horizon: its matrix products alone, against its whole predict call.

    .venv/bin/python benchmarks/predictor_floor.py NAME=CHECKPOINT ... [--rounds 400] [--out FILE.json]

CHECKPOINT "default" is the shipped model. For each predictor the matrix products
(aten::mm, addmm, bmm) of one eager ``predict`` on a real seed window are recorded
with their shapes (torch.profiler, record_shapes), then replayed on random tensors of
those shapes (one tensor per shape, see ``replay``); that replay is what the horizon
would cost if every other operation of the predict path (canonicalisation,
normalisation, the prior, bone re-projection, element-wise ops and copies, the
interpreter's dispatch) were free. Batch 1, one torch thread; each round times, in a
shuffled order, every predictor's traced ``predict`` and every replay once, so load on
the shared machine hits all alike; reported are medians and 10th / 90th percentiles
over the rounds and, for the first predictor against the others, the ratios: whole
against whole (the issue 9 speed condition) and the others' whole against the first's
floor (the most a faster graph of the first network could reach).
"""
import argparse
import os
import random
import time
from pathlib import Path

import bench_io
import numpy as np
import torch

from motion_synth_node.checkpoint import load_predictor

REPO = Path(__file__).resolve().parents[1]
MATRIX_PRODUCTS = {'aten::mm': torch.mm, 'aten::addmm': torch.addmm, 'aten::bmm': torch.bmm}


def recorded_products(predictor, seed, control) -> list[tuple[str, list]]:
    """Return [(op name, input shapes)] of the matrix products of one eager predict call."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        predictor.predict(seed, control)
    return [(event.name, [list(shape) for shape in event.input_shapes[:3]])
            for event in prof.events() if event.name in MATRIX_PRODUCTS]


def replay(products, generator: torch.Generator):
    """Return a function running the recorded products on random tensors of their shapes.

    Products of one shape share their tensors, as the LSTM's steps share their weights (a fresh
    tensor per step would stream its weights from memory 29 times); for the generator, whose
    layers of one shape have weights of their own, that makes the floor a little lower (kinder).
    """
    by_shape, calls = {}, []
    for name, shapes in products:
        tensors = [by_shape.setdefault(tuple(shape), torch.randn(*shape, generator=generator))
                   for shape in shapes if shape]
        calls.append((MATRIX_PRODUCTS[name], tensors))

    def run():
        for function, tensors in calls:
            function(*tensors)
    return run


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('models', nargs='+', metavar='NAME=CHECKPOINT')
    parser.add_argument('--rounds', type=int, default=400)
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    torch.set_num_threads(1)
    load = os.getloadavg()
    timed, shapes = {}, {}
    generator = torch.Generator().manual_seed(0)
    for item in args.models:
        name, _, path = item.partition('=')
        predictor = load_predictor(None if path == 'default' else path, num_threads=1)
        label = 'walk' if 'walk' in predictor.seed_windows else next(iter(predictor.seed_windows))
        seed = predictor.seed_windows[label][None]
        control = predictor.label_vector(label)[None]
        with torch.inference_mode():
            products = recorded_products(predictor, seed, control)
        predictor.trace()
        shapes[name] = products
        timed[f'{name} whole'] = lambda p=predictor, s=seed, c=control: p.predict(s, c)
        timed[f'{name} products'] = replay(products, generator)
    samples = {key: [] for key in timed}
    order = list(timed)
    rng = random.Random(0)
    with torch.inference_mode():
        for _ in range(20):                                          # warm-up
            for function in timed.values():
                function()
        for _ in range(args.rounds):
            rng.shuffle(order)
            for key in order:
                start = time.perf_counter()
                timed[key]()
                samples[key].append((time.perf_counter() - start) * 1e3)
    stats = {key: {'median': round(float(np.median(v)), 3), 'p10': round(float(np.percentile(v, 10)), 3),
                   'p90': round(float(np.percentile(v, 90)), 3)} for key, v in samples.items()}
    names = [item.partition('=')[0] for item in args.models]
    first = names[0]
    ratios = {other: {'whole_vs_whole': round(stats[f'{other} whole']['median']
                                              / stats[f'{first} whole']['median'], 2),
                      'whole_vs_first_products': round(stats[f'{other} whole']['median']
                                                       / stats[f'{first} products']['median'], 2),
                      'products_vs_products': round(stats[f'{other} products']['median']
                                                    / stats[f'{first} products']['median'], 2)}
              for other in names[1:]}
    summary = {'command': bench_io.command('predictor_floor.py'), 'machine': bench_io.machine(load),
               'batch': 1, 'torch_threads': 1, 'rounds': args.rounds,
               'matrix_products_per_call': {name: len(p) for name, p in shapes.items()},
               'matrix_product_mflop_per_call': {
                   name: round(sum(2 * int(np.prod(s[-2])) * s[-1][-1] for _, s in p) / 1e6, 2)
                   for name, p in shapes.items()},
               'ms': stats, f'ratios_against_{first}': ratios}
    bench_io.emit(summary, args.out)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
