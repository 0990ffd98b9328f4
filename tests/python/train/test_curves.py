"""Training curves: every run keeps its colour in every panel, also where an earlier run lacks a tag;
``per_weight`` puts arms that weight a reward term differently on one scale."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tgmp_train.runners.curves import CurvesConfig, figure, plot, read_scalars
from torch.utils.tensorboard import SummaryWriter


def write_run(path: Path, tags: dict[str, float]) -> Path:
    writer = SummaryWriter(str(path))
    for step in range(10):
        for tag, value in tags.items():
            writer.add_scalar(tag, value + step, step * 100)
    writer.close()
    return path


def test_a_run_keeps_its_colour_where_an_earlier_run_lacks_the_tag(tmp_path: Path) -> None:
    a = write_run(tmp_path / "a", {"episode/length": 1.0})
    b = write_run(tmp_path / "b", {"episode/length": 2.0, "reward/single_stance": 3.0})
    cfg = CurvesConfig(run_dirs=(a, b), labels=("A", "B"), tags=("episode/length", "reward/single_stance"))
    fig, summary = figure(cfg)
    length, stance = fig.axes
    colour_b = {line.get_color() for line in length.lines if line.get_label() == "B"}
    assert colour_b == {line.get_color() for line in stance.lines if line.get_label() == "B"} == {"C1"}
    assert [t.get_text() for t in length.get_legend().get_texts()] == ["A", "B"]
    assert summary["B: reward/single_stance"] == pytest.approx((5.0, 10.0))  # 5-wide average of 3..12
    assert "A: reward/single_stance" not in summary
    cfg.output = tmp_path / "curves.png"
    plot(cfg)
    assert cfg.output.stat().st_size > 0


def test_step_offsets_move_a_warm_started_run_beside_its_source(tmp_path: Path) -> None:
    a = write_run(tmp_path / "a", {"episode/length": 1.0})
    b = write_run(tmp_path / "b", {"episode/length": 2.0})
    cfg = CurvesConfig(run_dirs=(a, b), labels=("A", "B"), tags=("episode/length",), smooth=1)
    shifted = CurvesConfig(**{**cfg.__dict__, "step_offsets": (0, 5000)})
    (plain,) = figure(cfg)[0].axes
    (moved,) = figure(shifted)[0].axes
    for before, after, offset in zip(plain.lines, moved.lines, (0, 0, 5000, 5000), strict=True):
        np.testing.assert_array_equal(after.get_xdata(), before.get_xdata() + offset)
    with pytest.raises(ValueError, match="1 step offsets for 2 runs"):
        figure(CurvesConfig(**{**cfg.__dict__, "step_offsets": (3,)}))


def test_read_scalars_reads_the_named_tags_present_or_every_tag(tmp_path: Path) -> None:
    run = write_run(tmp_path / "a", {"episode/length": 1.0, "reward/total": 2.0})
    named = read_scalars(run, ("reward/total", "reward/missing"))
    assert list(named) == ["reward/total"]
    steps, values = named["reward/total"]
    np.testing.assert_array_equal(steps, np.arange(10) * 100)
    np.testing.assert_allclose(values, 2.0 + np.arange(10))
    every = read_scalars(run)
    assert sorted(every) == ["episode/length", "reward/total"]
    np.testing.assert_allclose(every["episode/length"][1], 1.0 + np.arange(10))


def write_manifest(run: Path, weights: dict[str, float]) -> None:
    (run / "manifest.json").write_text(json.dumps({"config": {"env": {"rewards": {"weights": weights}}}}))


def test_per_weight_divides_each_term_by_its_runs_weight(tmp_path: Path) -> None:
    a = write_run(tmp_path / "a", {"reward/ang_vel_tracking": 3.0, "reward/total": 1.0})
    b = write_run(tmp_path / "b", {"reward/ang_vel_tracking": 6.0, "episode/reward_ang_vel_tracking": 12.0})
    write_manifest(a, {"ang_vel_tracking": 3.0})
    write_manifest(b, {"ang_vel_tracking": 6.0})
    tags = ("reward/ang_vel_tracking", "episode/reward_ang_vel_tracking", "reward/total")
    cfg = CurvesConfig(run_dirs=(a, b), labels=("A", "B"), tags=tags, smooth=1, per_weight=True)
    fig, summary = figure(cfg)
    assert summary["A: reward/ang_vel_tracking"] == pytest.approx((1.0, 4.0))  # (3..12) / 3
    assert summary["B: reward/ang_vel_tracking"] == pytest.approx((1.0, 2.5))  # (6..15) / 6
    assert summary["B: episode/reward_ang_vel_tracking"] == pytest.approx((2.0, 3.5))
    assert summary["A: reward/total"] == pytest.approx((1.0, 10.0))  # not a term: as logged
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == [
        "reward/ang_vel_tracking / weight",
        "episode/reward_ang_vel_tracking / weight",
        "reward/total",
    ]


def test_per_weight_refuses_a_run_without_weights_or_with_the_term_off(tmp_path: Path) -> None:
    a = write_run(tmp_path / "a", {"reward/ang_vel_tracking": 3.0})
    cfg = CurvesConfig(run_dirs=(a,), tags=("reward/ang_vel_tracking",), per_weight=True)
    with pytest.raises(ValueError, match="no manifest.json"):
        figure(cfg)
    write_manifest(a, {"ang_vel_tracking": 0.0})
    with pytest.raises(ValueError, match="weight 0"):
        figure(cfg)
    (a / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="no readable"):
        figure(cfg)
