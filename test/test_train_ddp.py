"""The trainer under torchrun: 2 CPU processes (gloo) train a few steps and their replicas stay identical."""
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

from safetensors.torch import load_file

REPO = Path(__file__).resolve().parents[1]


def run_torchrun(command, timeout=120):
    """Run torchrun in its own process group; on timeout kill the whole group (workers included)."""
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        stdout, stderr = process.communicate()
        tail = stdout[-2000:] + stderr[-2000:]
        raise AssertionError(f'torchrun timed out after {timeout} s\n{tail}') from None
    return process.returncode, stdout, stderr

SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path

    import torch
    from safetensors.torch import save_file

    from motion_synth_node.training.config import load_train_config
    from motion_synth_node.training.distributed import setup_distributed, teardown_distributed
    from motion_synth_node.training.trainer import Trainer, load_dataset

    out = Path(sys.argv[1])
    config = load_train_config(sys.argv[2], sys.argv[3:])
    context = setup_distributed('cpu')
    assert context.world_size == 2 and torch.distributed.get_backend() == 'gloo'
    trainer = Trainer(config, load_dataset(config['data'], progress=False), out, context, progress=False)
    trainer.run()
    for name, net in trainer.networks.items():
        save_file({k: v.contiguous() for k, v in net.state_dict().items()},
                  str(out / f'{name}.rank{context.rank}.safetensors'))
    teardown_distributed()
""")


def test_two_process_ddp_replicas_stay_identical(tmp_path):
    script = tmp_path / 'ddp_train.py'
    script.write_text(SCRIPT)
    overrides = ['training.steps=4', 'training.warmup_steps=2', 'training.batch_size=8',
                 'training.num_threads=1', 'training.sample_every=0', 'training.checkpoint_every=2',
                 'model.generator.hidden=16', 'model.critic.hidden=16', 'model.classifier.hidden=16']
    command = [sys.executable, '-m', 'torch.distributed.run', '--standalone', '--nproc_per_node', '2',
               '--tee', '3', str(script), str(tmp_path), str(REPO / 'config/train/attention_wgan_gp.yaml'),
               *overrides]
    code, stdout, stderr = run_torchrun(command)
    assert code == 0, stdout[-3000:] + stderr[-3000:]
    for name in ('network', 'critic', 'classifier'):
        rank0 = load_file(str(tmp_path / f'{name}.rank0.safetensors'))
        rank1 = load_file(str(tmp_path / f'{name}.rank1.safetensors'))
        assert rank0.keys() == rank1.keys()
        for key in rank0:
            assert (rank0[key] == rank1[key]).all(), f'{name}.{key} differs between the replicas'
    # the run was real: rank 0 wrote its model, logs and resume state
    assert (tmp_path / 'model.safetensors').is_file() and (tmp_path / 'train_state.safetensors').is_file()
    assert len((tmp_path / 'losses.csv').read_text().splitlines()) == 5


def test_the_train_command_runs_under_torchrun(tmp_path):
    out = tmp_path / 'run'
    overrides = ['training.steps=3', 'model.lstm.hidden=16', 'training.batch_size=8',
                 'training.num_threads=1', 'training.sample_every=0']
    command = [sys.executable, '-m', 'torch.distributed.run', '--standalone', '--nproc_per_node', '2',
               '-m', 'motion_synth_node.cli', 'train', str(REPO / 'config/train/lstm.yaml'),
               '--out', str(out), '--no-progress', *[part for item in overrides for part in ('--set', item)]]
    code, stdout, stderr = run_torchrun(command)
    assert code == 0, stdout[-3000:] + stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['processes'] == 2 and summary['replicas_identical'] is True and summary['step'] == 3
