"""Recipe files: acemsl train --config FILE, and every shipped model's recipe resolves."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from acemsl.cli import main
from acemsl.config import RecipeConfig, load_config
from acemsl.registry import resolve_config

RECIPES = sorted((Path(__file__).parent.parent / "acemsl" / "configs" / "recipes").rglob("*.yaml"))


def test_there_is_a_recipe_for_every_shipped_model():
    models = {p.stem for p in (Path(__file__).parent.parent / "acemsl" / "models").glob("acemsl-*.onnx")}
    assert models and models <= {p.parent.name for p in RECIPES}
    for name in models:
        assert (RECIPES[0].parent.parent / name / "run.sh").is_file()


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_recipe_files_resolve(path, tmp_path):
    rec = load_config(path, RecipeConfig)
    init = None
    if rec.init_from is not None:  # made by an earlier step of run.sh: stand in a file of that name
        init = tmp_path / Path(rec.init_from).name
        init.write_bytes(b"")
    cfg = resolve_config(rec.method, rec.preset, rec.seed, rec.overrides, stages=rec.stages,
                         init_from=None if init is None else str(init))
    assert cfg.method == rec.method and cfg.net.encoder.freeze


@pytest.mark.slow
def test_train_with_a_config_file(tmp_path, capsys):
    recipe = tmp_path / "r.yaml"
    recipe.write_text(yaml.safe_dump({"method": "ppo-aec", "preset": "smoke", "seed": 3,
                                      "overrides": ["ppo.max_steps=64", "ppo.buffer_size=64", "env.t_max=10"]}))
    assert main(["train", "--config", str(recipe), "--run-dir", str(tmp_path / "run"), "--quiet",
                 "--set", "ppo.max_steps=128"]) == 0
    saved = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert saved["method"] == "ppo-aec" and saved["seed"] == 3 and saved["env"]["t_max"] == 10
    assert saved["ppo"]["max_steps"] == 128  # the command line's --set comes after the file's overrides
    assert (tmp_path / "run" / "stage1" / "final.pt").is_file()


def test_a_bad_recipe_names_the_file_and_field(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("method: ppo-aec\nseeds: 3\n")
    assert main(["train", "--config", str(bad), "--run-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("acemsl: error:") and "bad.yaml" in err and "seeds" in err


SHELL_FILES = sorted([*(Path(__file__).parent.parent / "acemsl" / "configs" / "recipes").rglob("*.sh"),
                      *(Path(__file__).parent.parent / "experiments").rglob("*.sh")])


@pytest.mark.parametrize("path", SHELL_FILES, ids=lambda p: str(p.relative_to(p.parents[1])))
def test_recipe_and_experiment_scripts_call_what_exists(path):
    """Every ``acemsl SUBCOMMAND`` (also as ``$A``) a recipe or experiment script runs is a subcommand,
    and every ``python scripts/X.py`` or ``bash FILE`` it runs is a file of the repository."""
    import re

    from acemsl.cli import build_parser

    root = Path(__file__).parent.parent
    import argparse

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    text = path.read_text()
    calls = re.findall(r"(?:\.venv/bin/acemsl|\$A)[ \t]+([a-z][a-z-]*)", text)
    assert all(c in sub.choices for c in calls), (calls, sorted(sub.choices))
    for f in re.findall(r"(?:python|bash)\s+((?:scripts|experiments|bench|configs)/[\w./-]+)", text):
        assert (root / f).is_file(), f
