"""torchrun / DistributedDataParallel set-up (gloo on CPU, nccl on GPU); a no-op in a single process."""
from __future__ import annotations

import os
from dataclasses import dataclass

import torch


@dataclass
class DistributedContext:
    """Where this process sits: rank, world size and device."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device('cpu')

    @property
    def enabled(self) -> bool:
        """True under torchrun with more than one process (or an initialised process group)."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """True on the process that writes logs and checkpoints."""
        return self.rank == 0


def setup_distributed(device: str = 'auto') -> DistributedContext:
    """Initialise the process group when launched by torchrun (WORLD_SIZE > 1); pick the device."""
    world_size = int(os.environ.get('WORLD_SIZE', '1'))
    rank = int(os.environ.get('RANK', '0'))
    local_rank = int(os.environ.get('LOCAL_RANK', '0'))
    use_cuda = device == 'cuda' or (device == 'auto' and torch.cuda.is_available())
    if use_cuda:
        torch.cuda.set_device(local_rank)
        chosen = torch.device('cuda', local_rank)
    else:
        chosen = torch.device('cpu')
    if world_size > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group(backend='nccl' if use_cuda else 'gloo')
    return DistributedContext(rank, world_size, local_rank, chosen)


def wrap(module: torch.nn.Module, context: DistributedContext) -> torch.nn.Module:
    """Return ``module`` in DistributedDataParallel when distributed (weights broadcast from rank 0)."""
    if not context.enabled:
        return module
    device_ids = [context.device.index] if context.device.type == 'cuda' else None
    return torch.nn.parallel.DistributedDataParallel(module, device_ids=device_ids)


def teardown_distributed(synchronize: bool = True) -> None:
    """Destroy the process group if one was created.

    With ``synchronize`` every process first waits at a barrier, so no process tears its gloo
    connections down while a peer is still working: a peer left alone has been seen to abort
    ("terminate called without an active exception"). Pass False after an error, when the peers
    may never reach the barrier.
    """
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        if synchronize:
            torch.distributed.barrier()
        torch.distributed.destroy_process_group()


def replicas_identical(modules, context: DistributedContext) -> bool:
    """Return True when every process holds bit-identical parameters and buffers (True if not distributed)."""
    if not context.enabled:
        return True
    mismatches = torch.zeros((), device=context.device)
    for module in modules:
        for tensor in module.state_dict().values():
            reference = tensor.detach().clone()
            torch.distributed.broadcast(reference, src=0)
            mismatches += (reference != tensor.detach()).sum()
    torch.distributed.all_reduce(mismatches)
    return mismatches.item() == 0
