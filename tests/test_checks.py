"""Config values that used to end in a bare ZeroDivisionError or a silent wrong result (an untrained
checkpoint, no grasps) are refused before any work with one sentence naming the key, its value and
the allowed range; on the command line that sentence and exit status 2, no traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from fingan.checks import ConfigValueError, check_config
from fingan.runtime import compose


@pytest.mark.parametrize(
    "override, sentence",
    [
        ("train.epochs=-1", "train.epochs must be a positive integer, got -1"),
        ("train.epochs=0", "train.epochs must be a positive integer, got 0"),
        ("train.batch_size=0", "train.batch_size must be a positive integer, got 0"),
        ("train.n_critic=0", "train.n_critic must be a positive integer, got 0"),
        ("train.checkpoint_every=0", "train.checkpoint_every must be a positive integer, got 0"),
        (
            "train.max_steps_per_epoch=0",
            "train.max_steps_per_epoch must be a positive integer or null, got 0",
        ),
    ],
)
def test_train_refuses_bad_values(tmp_path, override, sentence):
    from fingan.model.training import run_train

    cfg = compose(
        "train",
        [
            "profile=tiny",
            "tracking=none",
            override,
            f"output_dir={tmp_path}",
            f"data.root={tmp_path / 'no_dataset'}",
        ],
    )
    with pytest.raises(ConfigValueError) as err:
        run_train(cfg)
    assert str(err.value) == sentence


def test_annealing_baseline_refuses_zero_chains(tmp_path):
    from fingan.data.generation import run_generate
    from fingan.evaluation import run_evaluate
    from fingan.plan import run_plan

    sentence = "baseline.n_chains must be a positive integer, got 0"
    with pytest.raises(ConfigValueError, match=sentence):
        run_plan(
            compose(
                "plan",
                [
                    "profile=tiny",
                    "tracking=none",
                    "baseline.n_chains=0",
                    "dataset=primitives",
                    f"output_dir={tmp_path / 'plan'}",
                ],
            )
        )
    with pytest.raises(ConfigValueError, match=sentence):
        run_evaluate(
            compose(
                "evaluate",
                [
                    "profile=tiny",
                    "tracking=none",
                    "method=annealing",
                    "baseline.n_chains=0",
                    "dataset=primitives",
                ],
            ),
            tmp_path / "eval",
        )
    with pytest.raises(ConfigValueError, match=sentence):
        run_generate(
            compose(
                "generate",
                [
                    "profile=tiny",
                    "tracking=none",
                    "baseline.n_chains=0",
                    "dataset=primitives",
                    f"generate.cache_dir={tmp_path / 'cache'}",
                    f"output_dir={tmp_path / 'g'}",
                ],
            )
        )
    # Multi-FinGAN does not run the planner: its evaluation does not look at baseline.*
    ok = compose("evaluate", ["method=multifingan", "baseline.n_chains=0"])
    check_config(ok, "train", "sample")


@pytest.mark.parametrize("n", [0, -3])
def test_sample_refuses_non_positive_n(n):
    from fingan.sample import run_sample

    with pytest.raises(ConfigValueError, match=f"^n must be a positive integer, got {n}$"):
        run_sample(compose("sample", [f"n={n}", "checkpoint=/nonexistent"]))


def test_rules_accept_the_profiles_and_plain_dicts():
    for profile in ("default", "quick", "tiny"):
        check_config(compose("train", [f"profile={profile}"]), "train")
        check_config(compose("plan", [f"profile={profile}"]), "baseline")
        check_config(compose("sample", [f"profile={profile}"]), "sample")
    check_config({"train": {"epochs": 3}}, "train")  # absent keys are not checked
    with pytest.raises(ConfigValueError, match="got 2.5"):
        check_config({"train": {"batch_size": 2.5}}, "train")
    with pytest.raises(ConfigValueError, match="got True"):
        check_config({"n": True}, "sample")


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv, sentence",
    [
        (
            ["fingan.train", "train.epochs=-1", "profile=tiny", "tracking=none"],
            "train.epochs must be a positive integer, got -1",
        ),
        (["fingan.sample", "n=-3"], "n must be a positive integer, got -3"),
    ],
)
def test_command_line_prints_the_sentence_and_exits_2(tmp_path, argv, sentence):
    proc = subprocess.run(
        [sys.executable, "-m", *argv, f"hydra.run.dir={tmp_path}"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    assert f"error: {sentence}" in proc.stderr
    assert "Traceback" not in proc.stderr and "Error executing job" not in proc.stderr
