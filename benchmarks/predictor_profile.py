"""Where a traced predictor's time goes: torch.profiler over its predict calls, grouped by operation kind.

    .venv/bin/python benchmarks/predictor_profile.py NAME=CHECKPOINT ... [--calls 400] [--out FILE.json]

CHECKPOINT "default" is the shipped model. Each predictor runs through
``NetworkPredictor.trace()`` (the node's ``traced_inference``), batch 1, one torch
thread, ``predict`` on its stored walk seed window as in benchmarks/predictor_timing.py.
First ``--calls`` calls are timed bare (median, 10th / 90th percentile), each
followed by a call of the traced graph alone, then as many under
``torch.profiler``; the profiler's self CPU time of every aten operation is
summed per kind: matrix products (mm, addmm, bmm, matmul, linear),
softmax, element-wise arithmetic, copies and reshapes (cat, slice, expand,
copy, stack, ...) and the rest; per call, with the count of operations and the
ten most expensive ones; and per stage of the predict path, from
``torch.profiler.record_function`` ranges that this script wraps around the
stages before tracing (they are traced into the graph, two operations per stage;
the package's code is unchanged): canonicalisation, normalisation, the network (of which the
travel-blind input and the prior, for a generator that has them), denormalisation,
bone re-projection, the map back to the world frame, and the wrapper (numpy
in and out, the noise draw: the bare call minus the traced graph's call). The
profiler adds its own cost per operation, so its totals exceed the bare time;
the shares are what to read. Also counted: the operations of the frozen graph
(``graph.nodes()``), a measure of the per-call interpreter overhead.
"""
from __future__ import annotations

import argparse
import functools
import os
import time
from collections import defaultdict

import bench_io
import numpy as np
import torch

from motion_synth_node.checkpoint import load_predictor

KINDS = {
    'matrix products': ('mm', 'addmm', 'bmm', 'matmul', 'linear', 'baddbmm', 'mkldnn_linear', 'conv1d',
                        'convolution', '_convolution', 'mkldnn_convolution'),
    'softmax': ('softmax', '_softmax'),
    'element-wise': ('add', 'sub', 'mul', 'div', 'neg', 'sqrt', 'rsqrt', 'pow', 'sin', 'cos', 'atan2',
                     'cumsum', 'sum', 'mean', 'norm', 'linalg_vector_norm', 'clamp', 'where', 'abs',
                     'reciprocal', 'exp', 'leaky_relu', 'relu', 'gelu', 'tanh', 'sigmoid', 'square'),
    'copies and reshapes': ('cat', 'slice', 'select', 'expand', 'copy_', 'stack', 'view', 'reshape',
                            'unsqueeze', 'squeeze', 'transpose', 't', 'permute', 'contiguous', 'flatten',
                            'unflatten', 'index', 'gather', 'index_select', 'constant_pad_nd', 'pad',
                            'unfold', 'narrow', 'split', 'split_with_sizes', 'as_strided', 'empty',
                            'empty_like', 'zeros', 'ones', 'clone', 'to', '_to_copy', 'repeat',
                            'alias', 'resolve_conj', 'resolve_neg', 'detach', 'lift_fresh'),
}


def kind_of(name: str) -> str:
    """Return the kind of an aten operation name ('aten::addmm' -> 'matrix products')."""
    short = name.split('::')[-1]
    for kind, names in KINDS.items():
        if short in names:
            return kind
    return 'other'


def ranged(name: str, function):
    """Return ``function`` run inside a profiler range called ``name`` (traced into the graph)."""
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with torch.profiler.record_function(name):
            return function(*args, **kwargs)
    return wrapper


def wrap_stages(predictor) -> tuple[list[str], list[tuple]]:
    """Wrap the predict path's stages in profiler ranges (before tracing).

    Returns the range names and what :func:`unwrap` puts back once the graph is traced, so that the
    next model's stages are wrapped once, not twice.
    """
    from motion_synth_node.data import canonical
    from motion_synth_node.models import bones

    stages = {'canonicalize': (canonical, 'canonicalize'), 'to_world': (canonical, 'to_world'),
              'bone lengths (seed)': (bones, 'bone_lengths'),
              'bone re-projection': (bones, 'reproject_bone_lengths'),
              'normalize': (predictor.normalizer, 'normalize'),
              'denormalize': (predictor.normalizer, 'denormalize')}
    network = predictor.network
    stages['network'] = (network, 'infer' if hasattr(network, 'infer') else 'forward')
    inner_stages = (('network: travel-blind input', '_without_travel'), ('network: prior', '_prior_base'))
    for inner, method in inner_stages:
        if hasattr(network, method):
            stages[inner] = (network, method)
    originals = []
    for name, (owner, attribute) in stages.items():
        original = getattr(owner, attribute)
        originals.append((owner, attribute, original, attribute in vars(owner)))
        setattr(owner, attribute, ranged(name, original))
    return list(stages), originals


def unwrap(originals: list[tuple]) -> None:
    """Put back what :func:`wrap_stages` replaced (a wrapper over a class's method is deleted again)."""
    for owner, attribute, original, own in reversed(originals):
        if own:
            setattr(owner, attribute, original)
        else:
            delattr(owner, attribute)


def profile(predictor, seed, control, calls: int, stages: list[str]) -> dict:
    """Time ``calls`` bare predict calls, then profile as many; return the per-call breakdown."""
    generator = torch.Generator().manual_seed(0)
    for _ in range(20):                                           # warm-up
        predictor.predict(seed, control, generator=generator)
    bare, traced_call = [], []                  # predict and the traced graph alone, alternately
    noise = predictor.sample_noise(1, generator)
    inputs = [torch.from_numpy(seed), torch.from_numpy(control)] + ([] if noise is None else [noise])
    for _ in range(calls):
        start = time.perf_counter()
        predictor.predict(seed, control, generator=generator)
        middle = time.perf_counter()
        with torch.inference_mode():
            predictor.traced(*inputs)
        traced_call.append(time.perf_counter() - middle)
        bare.append(middle - start)
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        for _ in range(calls):
            predictor.predict(seed, control, generator=generator)
    per_kind = defaultdict(float)
    per_op = defaultdict(float)
    per_stage = {}
    op_count = 0
    for event in prof.key_averages():
        if event.key in stages:
            per_stage[event.key] = event.cpu_time_total
        if not event.key.startswith('aten::'):
            continue
        per_kind[kind_of(event.key)] += event.self_cpu_time_total
        per_op[event.key] += event.self_cpu_time_total
        op_count += event.count
    profiled_us = sum(per_kind.values())
    top = sorted(per_op.items(), key=lambda item: -item[1])[:10]
    wrapper_ms = float(np.median(bare) - np.median(traced_call)) * 1e3
    graph = predictor.traced.graph if predictor.traced is not None else None
    return {
        'bare_ms_per_call': {'median': round(float(np.median(bare)) * 1e3, 3),
                             'p10': round(float(np.percentile(bare, 10)) * 1e3, 3),
                             'p90': round(float(np.percentile(bare, 90)) * 1e3, 3)},
        'profiled_aten_self_ms_per_call': round(profiled_us / calls / 1e3, 3),
        'aten_ops_per_call': round(op_count / calls, 1),
        'graph_nodes': None if graph is None else sum(1 for _ in graph.nodes()),
        'share_by_kind': {kind: round(us / profiled_us, 3) for kind, us in
                          sorted(per_kind.items(), key=lambda item: -item[1])},
        'ms_per_call_by_kind': {kind: round(us / calls / 1e3, 3) for kind, us in
                                sorted(per_kind.items(), key=lambda item: -item[1])},
        'top_ops_ms_per_call': {name: round(us / calls / 1e3, 4) for name, us in top},
        'traced_graph_call_ms_median': round(float(np.median(traced_call)) * 1e3, 3),
        'stages_profiled_ms_per_call': {name: round(per_stage.get(name, 0.0) / calls / 1e3, 3)
                                        for name in stages},
        'wrapper_ms_per_call': round(wrapper_ms, 3),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('models', nargs='+', metavar='NAME=CHECKPOINT')
    parser.add_argument('--calls', type=int, default=400)
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    torch.set_num_threads(1)
    load = os.getloadavg()
    results = {}
    for item in args.models:
        name, _, path = item.partition('=')
        predictor = load_predictor(None if path == 'default' else path, num_threads=1)
        stages, originals = wrap_stages(predictor)
        predictor.trace()
        unwrap(originals)
        label = 'walk' if 'walk' in predictor.seed_windows else next(iter(predictor.seed_windows))
        seed, control = predictor.seed_windows[label][None], predictor.label_vector(label)[None]
        results[name] = {'checkpoint': path, **profile(predictor, seed, control, args.calls, stages)}
    bench_io.emit({'command': bench_io.command('predictor_profile.py'),
                   'machine': bench_io.machine(load, torch_threads=1), 'models': results}, args.out)


if __name__ == '__main__':
    main()
