"""Training curves: every run keeps its colour in every panel, also where an earlier run lacks a tag."""

from __future__ import annotations

from pathlib import Path

import pytest
from tgmp_train.runners.curves import CurvesConfig, figure, plot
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
