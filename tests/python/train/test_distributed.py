"""Data-parallel training (`tgmp_train.distributed`) with the gloo backend on the CPU: two ranks
holding half of a rollout buffer each make the update that one process makes on the whole
buffer; `torchrun` runs `tgmp-train train-policy` on two ranks, rank 0 writes the checkpoint with
both ranks' streams, and a two-rank run resumes from it."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from tgmp_train import distributed
from tgmp_train.algorithms.ppo import PPO, PPOConfig
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.modules.discriminator import EmpiricalNormalization
from tgmp_train.runners.on_policy import load_checkpoint
from tgmp_train.runners.protocol import EXPERT_STATE_DIM, NUM_ACTIONS, PROPRIO_DIM, SCAN_DIM, SCAN_SHAPE
from tgmp_train.storage.rollout import RolloutStorage

STEPS, ENVS, PRIVILEGED = 6, 8, 5
PPO_CFG = PPOConfig(num_steps_per_env=STEPS, num_mini_batches=1, num_learning_epochs=3)


def _rollout(envs: slice) -> dict[str, torch.Tensor]:
    """A fixed rollout of ENVS robots (the same numbers on every rank), restricted to `envs`."""
    g = torch.Generator().manual_seed(7)

    def draw(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=g)

    data = {
        "proprio": draw(STEPS, ENVS, PROPRIO_DIM),
        "height_scan": draw(STEPS, ENVS, SCAN_DIM),
        "privileged": 3.0 + 2.0 * draw(STEPS, ENVS, PRIVILEGED),
        "actions": draw(STEPS, ENVS, NUM_ACTIONS),
        "rewards": draw(STEPS, ENVS),
        "dones": (draw(STEPS, ENVS) > 1.2).float(),
        "last_values": draw(ENVS),
    }
    return {k: v[:, envs] if v.dim() > 1 else v[envs] for k, v in data.items()}


def _networks() -> ActorCritic:
    """Small actor-critic networks, the same on every call (seeded)."""
    torch.manual_seed(0)
    return ActorCritic(
        PROPRIO_DIM,
        SCAN_SHAPE,
        PRIVILEGED,
        NUM_ACTIONS,
        actor_hidden_dims=(32, 16),
        critic_hidden_dims=(32, 16),
    )


def _update(envs: slice) -> dict[str, torch.Tensor]:
    """One PPO update (with the privileged normaliser's update first) on the robots `envs` of the
    fixed rollout, from networks seeded the same everywhere; returns what it changed."""
    ac = _networks()
    distributed.broadcast_parameters(ac)
    ppo = PPO(ac, PPO_CFG, torch.Generator().manual_seed(1 + distributed.rank()))
    data = _rollout(envs)
    n = data["rewards"].shape[1]
    storage = RolloutStorage(
        STEPS, n, PROPRIO_DIM, SCAN_DIM, PRIVILEGED, EXPERT_STATE_DIM, NUM_ACTIONS, "cpu"
    )
    with torch.no_grad():
        for t in range(STEPS):
            ac.update_normalization(data["privileged"][t])
        for t in range(STEPS):
            dist_t = ac.distribution(data["proprio"][t], data["height_scan"][t], data["privileged"][t])
            storage.add(
                proprio=data["proprio"][t],
                height_scan=data["height_scan"][t],
                privileged=data["privileged"][t],
                expert_state=torch.zeros(n, EXPERT_STATE_DIM),
                next_expert_state=torch.zeros(n, EXPERT_STATE_DIM),
                actions=data["actions"][t],
                mean=dist_t.mean,
                std=dist_t.stddev,
                log_probs=dist_t.log_prob(data["actions"][t]).sum(dim=-1),
                values=ac.evaluate(data["proprio"][t], data["height_scan"][t], data["privileged"][t]),
                rewards=data["rewards"][t],
                dones=data["dones"][t],
            )
    storage.compute_returns(data["last_values"], PPO_CFG.gamma, PPO_CFG.lam)
    stats = ppo.update(storage)
    normaliser = EmpiricalNormalization(3)
    normaliser.update(data["privileged"].reshape(-1, PRIVILEGED)[:, :3])
    return {
        "params": torch.cat([p.detach().reshape(-1) for p in ac.parameters()]),
        "buffers": torch.cat([b.detach().double().reshape(-1) for b in ac.buffers()]),
        "learning_rate": torch.tensor(stats["policy/learning_rate"]),
        "normaliser": torch.cat(
            [normaliser.mean.double(), normaliser.var.double(), normaliser.count.reshape(1)]
        ),
    }


def _rank(rank: int, world: int, init: str, out: str) -> None:
    dist.init_process_group("gloo", init_method=init, rank=rank, world_size=world)
    torch.set_num_threads(1)
    half = ENVS // world
    result = _update(slice(rank * half, (rank + 1) * half))
    torch.save(result, Path(out) / f"rank{rank}.pt")
    dist.destroy_process_group()


def test_two_ranks_with_half_the_buffer_each_make_the_update_of_one_process_with_all_of_it(
    tmp_path: Path,
) -> None:
    mp.spawn(_rank, args=(2, f"file://{tmp_path / 'pg'}", str(tmp_path)), nprocs=2, join=True)
    ranks = [torch.load(tmp_path / f"rank{r}.pt") for r in range(2)]
    single = _update(slice(0, ENVS))
    for name in single:
        torch.testing.assert_close(ranks[0][name], ranks[1][name], rtol=0, atol=0, msg=name)
        torch.testing.assert_close(ranks[0][name], single[name], rtol=1e-4, atol=1e-5, msg=name)
    # The update did move the networks, and one rank alone would have moved them elsewhere.
    moved = single["params"] - torch.cat([p.detach().reshape(-1) for p in _networks().parameters()])
    assert moved.abs().max() > 1e-3
    half = _update(slice(0, ENVS // 2))
    assert (half["params"] - single["params"]).abs().max() > 1e-4


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    script = shutil.which("tgmp-train", path=str(Path(sys.executable).parent))
    assert script is not None, "tgmp-train is not installed beside this Python"
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc-per-node",
        "2",
        "--master-addr",
        "127.0.0.1",
        "--master-port",
        str(_free_port()),
        script,
        *args,
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("resume", [False, True], ids=["start", "resume"])
def test_torchrun_trains_on_two_ranks_and_rank_zero_writes_both_ranks_streams(
    tmp_path: Path, resume: bool
) -> None:
    run = tmp_path / "run"
    flags = [
        "train-policy",
        "--method",
        "baseline-rl",
        "--env.num-envs",
        "4",
        "--env.terrain.kinds",
        "flat",
        "--env.sim.nthread",
        "1",
        "--ppo.num-steps-per-env",
        "8",
        "--ppo.num-mini-batches",
        "2",
        "--ppo.num-learning-epochs",
        "1",
        "--runner.save-interval",
        "1",
        "--runner.no-progress",
        "--runner.no-tensorboard",
        "--runner.torch-threads",
        "1",
        "--runner.log-dir",
        str(run),
    ]
    done = _torchrun([*flags, "--runner.max-iterations", "2"], tmp_path)
    assert done.returncode == 0, done.stderr[-4000:]
    if resume:
        done = _torchrun([*flags, "--runner.max-iterations", "3", "--runner.resume", str(run)], tmp_path)
        assert done.returncode == 0, done.stderr[-4000:]
    iterations = 3 if resume else 2
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["world_size"] == 2
    # Both ranks' samples count: 2 ranks x 4 robots x 8 steps per iteration.
    assert manifest["env_steps"] == iterations * 2 * 4 * 8
    state = load_checkpoint(run / f"model_{iterations}.pt")
    streams = state["rank_streams"]
    assert len(streams) == 2
    # Each rank stepped its own robots (its own seed): their random streams differ.
    assert not torch.equal(streams[0]["generator"], streams[1]["generator"])
    assert streams[0]["env"]["rng"] != streams[1]["env"]["rng"]
    assert "data-parallel rank 1 of 2" in done.stderr
