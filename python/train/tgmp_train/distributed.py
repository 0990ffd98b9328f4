"""Data-parallel training across processes, as rsl_rl does it: launch with `torchrun`.

    torchrun --nproc-per-node 2 $(which tgmp-train) train-policy --recipe walk_flat ...

Every rank (process) steps its own robots (its own environment seed and random streams) and
keeps a full copy of the networks. The copies start equal (rank 0's parameters are broadcast),
and stay equal: each gradient is averaged over the ranks before the optimiser step, the adaptive
learning rate follows the KL averaged over the ranks, the running normalisers merge the batch
moments of every rank, and the advantages are standardised with the moments of all ranks'
buffers. So with equal buffers per rank an update is the update one process would make on the
union of the buffers taken as one mini-batch set (tested with the gloo backend on the CPU).
Rank 0 alone writes TensorBoard events, checkpoints and the manifest.

On CUDA each rank takes the GPU `LOCAL_RANK` and the NCCL backend; on the CPU gloo.
Without `torchrun` (no `WORLD_SIZE` > 1 in the environment) nothing here does anything.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import torch
import torch.distributed as dist


def active() -> bool:
    """A process group with more than one rank is running."""
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def rank() -> int:
    """This process's rank (0 when not distributed)."""
    return dist.get_rank() if active() else 0


def world_size() -> int:
    """Number of ranks (1 when not distributed)."""
    return dist.get_world_size() if active() else 1


def is_main() -> bool:
    """This process writes logs and checkpoints (rank 0, or the only process)."""
    return rank() == 0


def init_from_environment(device: str) -> tuple[int, int, str]:
    """Joins the process group that `torchrun` describes in the environment (RANK, WORLD_SIZE,
    LOCAL_RANK, MASTER_ADDR, MASTER_PORT); a no-op for a single process.

    Args:
        device: The configured torch device ("cpu", "cuda"); "cuda" becomes this rank's GPU.

    Returns:
        (rank, world size, device of this rank).

    Raises:
        ValueError: The environment's rank variables are not integers, or a CUDA rank has no GPU.
    """
    try:
        size = int(os.environ.get("WORLD_SIZE", "1"))
        global_rank = int(os.environ.get("RANK", "0"))
        local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    except ValueError as err:
        raise ValueError(f"WORLD_SIZE, RANK and LOCAL_RANK must be integers: {err}") from err
    if size <= 1:
        return 0, 1, device
    if not 0 <= global_rank < size:
        raise ValueError(f"RANK {global_rank} is outside [0, WORLD_SIZE = {size})")
    if device.startswith("cuda"):
        if local_rank >= torch.cuda.device_count():
            raise ValueError(f"LOCAL_RANK {local_rank} has no GPU ({torch.cuda.device_count()} visible)")
        device = f"cuda:{local_rank}"
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    return dist.get_rank(), dist.get_world_size(), device


def broadcast_parameters(module: torch.nn.Module) -> None:
    """Gives every rank rank 0's parameters and buffers."""
    if not active():
        return
    for tensor in [*module.parameters(), *module.buffers()]:
        dist.broadcast(tensor.data, src=0)


def average_gradients(parameters: Iterable[torch.nn.Parameter]) -> None:
    """Replaces each gradient by its mean over the ranks (one all-reduce of the flattened
    gradients; a parameter without a gradient counts as zero)."""
    if not active():
        return
    params = list(parameters)
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= dist.get_world_size()
    offset = 0
    for p, g in zip(params, grads, strict=True):
        p.grad = flat[offset : offset + g.numel()].view_as(g).clone()
        offset += g.numel()


def mean(value: float, device: torch.device | str) -> float:
    """The mean of a scalar over the ranks, reduced on `device` (NCCL reduces CUDA tensors only:
    pass the device the training runs on)."""
    if not active():
        return value
    t = torch.tensor([value], dtype=torch.float64, device=device)
    dist.all_reduce(t)
    return float(t) / dist.get_world_size()


def moments(x: torch.Tensor) -> tuple[float, torch.Tensor, torch.Tensor]:
    """Count, mean and (biased) variance along dim 0 of the rows of `x` on every rank together.

    Args:
        x: (B, ...) rows of this rank (the same B on every rank is not required).

    Returns:
        (total rows, mean (...), variance (...)), equal on every rank.
    """
    count = float(x.shape[0])
    if not active():
        return count, x.mean(dim=0), x.var(dim=0, unbiased=False)
    stats = torch.cat(
        [
            torch.tensor([count], dtype=torch.float64, device=x.device),
            x.sum(dim=0).reshape(-1).double(),
            x.double().square().sum(dim=0).reshape(-1),
        ]
    )
    dist.all_reduce(stats)
    total = float(stats[0])
    d = (stats.numel() - 1) // 2
    mu = stats[1 : 1 + d] / total
    var = (stats[1 + d :] / total - mu.square()).clamp_min(0.0)
    shape = x.shape[1:]
    return total, mu.to(x.dtype).reshape(shape), var.to(x.dtype).reshape(shape)


def gather_objects(obj: object) -> list[object] | None:
    """Every rank's `obj` (picklable), as a list in rank order on rank 0 and None elsewhere;
    `[obj]` for a single process. Every rank must call it."""
    if not active():
        return [obj]
    gathered: list[object] | None = [None] * dist.get_world_size() if is_main() else None
    dist.gather_object(obj, gathered, dst=0)
    return gathered


def shutdown() -> None:
    """Leaves the process group (a no-op for a single process)."""
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()
