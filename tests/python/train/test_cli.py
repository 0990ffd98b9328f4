"""`tgmp-train`: every stage and tool is a subcommand, dispatched to the module's own command."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tgmp_train import cli
from tgmp_train.data.bvh import load_bvh
from tgmp_train.data.errors import MotionFormatError
from tgmp_train.data.gmr import load_gmr_pickle
from tgmp_train.data.retarget import RetargetArgs, RetargetConfig, retarget_bvh
from tgmp_train.eval.walking import WalkingEvalConfig
from tgmp_train.runners.curves import CurvesConfig


def test_the_tool_subcommands_parse_into_their_module_configs(tmp_path: Path) -> None:
    args = cli.parse(
        ["retarget", "--bvh", "a.bvh", "--output", str(tmp_path / "a.pkl"), "--config.fps", "25"]
    )
    assert isinstance(args, RetargetArgs) and args.config.fps == 25.0 and args.bvh == Path("a.bvh")
    walking = cli.parse(["eval-walking", "--policy", "p.pt", "--trials", "8"])
    assert isinstance(walking, WalkingEvalConfig) and walking.trials == 8
    assert isinstance(cli.parse(["curves", "--run-dirs", "a", "b", "--labels", "A", "B"]), CurvesConfig)
    assert set(cli.TOOL_COMMANDS.values()) >= {cli.retarget.retarget_file, cli.walking.execute}


def test_retarget_writes_the_motion_retarget_bvh_computes(cmu_bvh: Path, kuavo, tmp_path: Path) -> None:
    out = tmp_path / "walk.pkl"
    cli.run(cli.parse(["retarget", "--bvh", str(cmu_bvh), "--output", str(out), "--config.fps", "10"]))
    written = load_gmr_pickle(out)
    direct, _ = retarget_bvh(load_bvh(cmu_bvh), kuavo, RetargetConfig(fps=10.0))
    assert written.fps == direct.fps and written.num_frames == direct.num_frames
    np.testing.assert_allclose(written.dof_pos, direct.dof_pos, atol=1e-9)


def test_retarget_names_a_malformed_bvh(tmp_path: Path) -> None:
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    with pytest.raises(MotionFormatError, match="bad.bvh"):
        cli.run(RetargetArgs(bvh=bad, output=tmp_path / "out.pkl"))
    assert not (tmp_path / "out.pkl").exists()


def test_the_top_level_help_says_what_each_subcommand_does(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        cli.parse(["--help"])
    assert stop.value.code == 0
    listing = " ".join(capsys.readouterr().out.replace("│", " ").split())
    for name in ("train-policy", "eval-walking", "sim2sim", "render", "curves", "pipeline"):
        assert name in listing
    assert "the flat-ground walking milestone" in listing
    assert "plot training curves" in listing


@pytest.mark.parametrize("name", [name for name, _, _ in cli.SUBCOMMANDS])
def test_every_subcommand_prints_its_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        cli.parse([name, "--help"])
    assert stop.value.code == 0
    assert f"{name} [-h]" in capsys.readouterr().out
