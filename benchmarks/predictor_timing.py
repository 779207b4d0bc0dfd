"""Milliseconds per 1 s horizon of trained predictors: batch 1, one torch thread, interleaved in one process.

    .venv/bin/python benchmarks/predictor_timing.py NAME=CHECKPOINT[:traced] ... [--rounds 300]
        [--gap-ms 0] [--repeat 1] [--out FILE.json]

CHECKPOINT "default" is the shipped model; ``:traced`` runs it through
``NetworkPredictor.trace()`` (the node's ``traced_inference``); ``:compiled`` through torch.compile of
the exported predict path (:func:`compile_predict_path`, batch 1 only); ``:onnx`` through ONNX Runtime
(:func:`onnx_predict_path`, batch 1 only; needs ``pip install onnxruntime==1.31.1 onnx==1.23.2
onnxscript==0.7.2``, not package dependencies); ``:bf16`` traces it with every convolution's matrix
product in bfloat16 (:func:`trace_bf16_convolutions`); ``:forward`` runs a
generator through its training ``forward`` (PyTorch's convolutions) instead of
the predictor's ``Generator.infer`` (time-major matrix products, the same numbers). ``--gap-ms``
sleeps that long before each call, as the node's generation thread idles between
seeds (33 ms at 30 Hz): a call after an idle gap finds the CPU cold. Each round
calls every predictor once (``predict`` on a real stored seed window, with the
label's one-hot control, as the synthesizer does) in a shuffled
order, so a load spike on the shared machine hits all of them alike; reported are the median and
the 10th / 90th percentiles over the rounds, the ratio of medians to the first model, and the load
average before and after. ``--repeat R`` calls each predictor R times in a row within a round: the
first call of each run of calls is the one reported as before (it follows another model's calls, or
the idle gap: other work), and calls 2..R are reported apart as ``back_to_back`` (the same call
again at once: warm). A cold start costs a 1 ms model a larger share than a 12 ms one: the ratios differ.
"""
import argparse
import json
import os
import random
import time
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.checkpoint import load_predictor

REPO = Path(__file__).resolve().parents[1]


def traced_batch_one(predictor) -> tuple:
    """Trace ``predictor`` (weights frozen, noise drawn outside); return batch-1 (seed, control[, noise])."""
    predictor.trace()
    label = next(iter(predictor.seed_windows))
    seed = torch.from_numpy(predictor.seed_windows[label][None])
    control = torch.from_numpy(predictor.label_vector(label)[None])
    noise = predictor.sample_noise(1)
    return (seed, control) if noise is None else (seed, control, noise)


def compile_predict_path(predictor):
    """Run ``predictor.predict`` through torch.compile of its whole predict path instead of the traced graph.

    ``predict_tensor`` exported (``torch.export``, non-strict, batch 1), then compiled by Inductor with
    frozen weights and its C++ wrapper (needs a C++ compiler; 10-20 s a model); the predictor calls
    it where it would call its traced graph. Tried for issue 9's speed condition, not in the package.
    """
    inputs = traced_batch_one(predictor)
    with torch.no_grad():
        exported = torch.export.export(predictor.predict_path(), inputs, strict=False)
    options = {'freezing': True, 'cpp_wrapper': True}
    compiled = torch.compile(exported.module(), dynamic=False, options=options)
    with torch.inference_mode():                                # as predict() calls it
        compiled(*inputs)
    predictor.traced = compiled


def trace_bf16_convolutions(predictor):
    """Trace ``predictor`` with each generator convolution's matrix product in bfloat16 (the rest float32).

    Inputs, weights and bias of :func:`~motion_synth_node.models.layers.conv1d_time_major` are cast to
    bfloat16 (the weights once: constants of the frozen graph), its output back to float32. This CPU has
    AVX512-BF16, where one such product alone runs in about half the time. Tried for issue 9's speed
    condition, not in the package.
    """
    from types import SimpleNamespace

    from motion_synth_node.models import generator, layers

    exact = layers.conv1d_time_major

    def in_bf16(x, conv):
        half = SimpleNamespace(kernel_size=conv.kernel_size, padding=conv.padding,
                               weight=conv.weight.bfloat16(), bias=conv.bias.bfloat16())
        return exact(x.bfloat16(), half).float()

    layers.conv1d_time_major = generator.conv1d_time_major = in_bf16
    try:
        predictor.trace()
    finally:
        layers.conv1d_time_major = generator.conv1d_time_major = exact


def onnx_predict_path(predictor):
    """Run ``predictor.predict`` through ONNX Runtime (one thread) of its exported predict path instead.

    ``predict_tensor`` exported by ``torch.onnx.export`` (the dynamo exporter, batch 1) into a
    temporary file, run by an ONNX Runtime CPU session with one intra-op and one inter-op thread and
    every graph optimisation; the predictor calls it where it would call its traced graph. Tried for
    issue 9's speed condition (another runtime with less overhead per operation), not in the package.
    """
    import tempfile
    import warnings

    import onnxruntime

    inputs = traced_batch_one(predictor)
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    with tempfile.TemporaryDirectory() as folder, torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter('ignore')
        path = f'{folder}/predict_path.onnx'
        torch.onnx.export(predictor.predict_path(), inputs, path, dynamo=True, optimize=True, verbose=False)
        session = onnxruntime.InferenceSession(path, options, providers=['CPUExecutionProvider'])
    names = [item.name for item in session.get_inputs()]

    def run(*tensors):
        feed = dict(zip(names, (t.numpy() for t in tensors), strict=True))
        return torch.from_numpy(session.run(None, feed)[0])

    difference = (run(*inputs) - predictor.traced(*inputs)).abs().max().item()
    if difference > 1e-4:
        raise SystemExit(f'ONNX Runtime differs from the traced graph by {difference:.3g} m')
    predictor.traced = run


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('models', nargs='+', metavar='NAME=CHECKPOINT')
    parser.add_argument('--rounds', type=int, default=300)
    parser.add_argument('--gap-ms', type=float, default=0.0, help='idle time before each call')
    parser.add_argument('--repeat', type=int, default=1,
                        help='calls of each predictor in a row per round (2..R reported as back_to_back)')
    parser.add_argument('--out', default=str(REPO / 'benchmarks' / 'predictor_timing.json'))
    args = parser.parse_args()
    torch.set_num_threads(1)
    predictors = {}
    for item in args.models:
        name, _, path = item.partition('=')
        path, _, mode = path.partition(':')
        predictors[name] = load_predictor(None if path == 'default' else path, num_threads=1)
        if mode == 'traced':
            predictors[name].trace()
        elif mode == 'compiled':
            compile_predict_path(predictors[name])
        elif mode == 'onnx':
            onnx_predict_path(predictors[name])
        elif mode == 'bf16':
            trace_bf16_convolutions(predictors[name])
        elif mode == 'forward':
            network = predictors[name].network
            network.infer = network.forward          # this instance only: the path before Generator.infer
        elif mode:
            raise SystemExit(f'unknown mode {mode!r} (traced, compiled, onnx, bf16, forward)')
    inputs = {}
    for name, predictor in predictors.items():
        label = 'walk' if 'walk' in predictor.seed_windows else next(iter(predictor.seed_windows))
        inputs[name] = (predictor.seed_windows[label][None], predictor.label_vector(label)[None])
        for _ in range(5):                                                   # warm-up
            predictor.predict(*inputs[name], generator=torch.Generator().manual_seed(0))
    times = {name: [] for name in predictors}
    warm_times = {name: [] for name in predictors}
    order = list(predictors)
    rng = random.Random(0)
    load_before = os.getloadavg()
    for _ in range(args.rounds):
        rng.shuffle(order)
        for name in order:
            for call in range(max(1, args.repeat)):
                generator = torch.Generator().manual_seed(0)
                if args.gap_ms and call == 0:
                    time.sleep(args.gap_ms / 1000)
                start = time.perf_counter()
                predictors[name].predict(*inputs[name], generator=generator)
                (warm_times if call else times)[name].append(1000 * (time.perf_counter() - start))
    load_after = os.getloadavg()
    first = next(iter(predictors))
    rows = {}
    for name, values in times.items():
        p10, median, p90 = np.percentile(values, [10, 50, 90])
        rows[name] = {'checkpoint': dict(item.partition('=')[::2] for item in args.models)[name],
                      'kind': predictors[name].kind, 'horizon_frames': predictors[name].future_frames,
                      'ms_median': round(float(median), 3), 'ms_p10': round(float(p10), 3),
                      'ms_p90': round(float(p90), 3),
                      'parameters': sum(p.numel() for p in predictors[name].network.parameters())}
        if warm_times[name]:
            p10, median, p90 = np.percentile(warm_times[name], [10, 50, 90])
            rows[name]['back_to_back'] = {'ms_median': round(float(median), 3),
                                          'ms_p10': round(float(p10), 3), 'ms_p90': round(float(p90), 3)}
    for row in rows.values():
        row[f'median_ratio_to_{first}'] = round(row['ms_median'] / rows[first]['ms_median'], 2)
        if 'back_to_back' in row:
            row['back_to_back'][f'median_ratio_to_{first}'] = round(
                row['back_to_back']['ms_median'] / rows[first]['back_to_back']['ms_median'], 2)
    result = {'command': 'python benchmarks/predictor_timing.py ' + ' '.join(args.models)
              + f' --rounds {args.rounds} --gap-ms {args.gap_ms:g} --repeat {args.repeat}',
              'batch': 1, 'torch_threads': 1, 'rounds': args.rounds, 'gap_ms': args.gap_ms,
              'repeat': args.repeat,
              'load_average_1_5_15_before': [round(v, 2) for v in load_before],
              'load_average_1_5_15_after': [round(v, 2) for v in load_after],
              'models': rows}
    Path(args.out).write_text(json.dumps(result, indent=2) + '\n')
    print(json.dumps(result, indent=2))


if __name__ == '__main__':
    main()
