"""Training on several processes under `torchrun` (PyTorch DDP): the process group, and the
agreements every rank must reach so that the ranks' collectives keep pairing up (the same
start step, the same stop step), and the check that the replicas stayed in step."""

from __future__ import annotations

import logging
import os
import threading

import torch

from policy.config import PolicyError
from policy.model import VLAModel

log = logging.getLogger(__name__)


def setup(device: torch.device) -> tuple[int, int, torch.device]:
    """(rank, world size, device) and the process group when run under torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        return 0, 1, device
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if device.type == "cuda":
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    return dist.get_rank(), world, device


def teardown(world: int) -> None:
    """End the process group once training is over: left to the interpreter's exit, gloo's
    threads were sometimes torn down still running, and the rank died with "terminate called
    without an active exception" after its work was done (a CI failure)."""
    if world == 1:
        return
    import torch.distributed as dist

    if dist.is_initialized():
        dist.barrier()  # no rank leaves while another still talks to it
        dist.destroy_process_group()


def stop_agreed(stop: threading.Event, world: int, device: torch.device) -> bool:
    """Whether to stop before the next step. Under DDP every rank must take the same number of
    steps (a rank that leaves the loop alone leaves the others waiting in their gradient
    all-reduce), so a stop asked of any rank (SIGTERM reaches them at different moments) is
    agreed by all before the step."""
    if world == 1:
        return stop.is_set()
    import torch.distributed as dist

    flag = torch.tensor([float(stop.is_set())], device=device)
    dist.all_reduce(flag, op=dist.ReduceOp.MAX)
    return bool(flag.item())


def check_same_start(start: int, device: torch.device) -> None:
    """Every rank resumes at the same step, or none starts: a rank whose --out folder is not the
    one rank 0 resumed from would take another number of steps, and the ranks' collectives
    would no longer pair up."""
    import torch.distributed as dist

    lo = torch.tensor([float(start)], device=device)
    hi = lo.clone()
    dist.all_reduce(lo, op=dist.ReduceOp.MIN)
    dist.all_reduce(hi, op=dist.ReduceOp.MAX)
    if lo.item() != hi.item():
        raise PolicyError(
            f"the ranks would resume at steps {int(lo.item())} to {int(hi.item())}: under "
            "torchrun on several nodes, --out must be a folder every node reaches"
        )


def replica_spread(model: VLAModel) -> float:
    """The largest difference between the ranks' copies of any trained weight (0 when DDP kept
    them in step, as it must: every rank applies the same averaged gradients). Element-wise
    MAX and MIN all-reduces: two copies of the weights, whatever the number of ranks."""
    import torch.distributed as dist

    flat = torch.cat([p.detach().reshape(-1).float() for p in model.trainable_parameters()])
    hi, lo = flat.clone(), flat.clone()
    dist.all_reduce(hi, op=dist.ReduceOp.MAX)
    dist.all_reduce(lo, op=dist.ReduceOp.MIN)
    spread = float((hi - lo).max())
    if spread > 0:
        log.warning("DDP replicas differ by up to %.3g after training", spread)
    return spread
