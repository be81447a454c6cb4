"""The ``basil`` command, run as a user runs it (a subprocess), for every face and error."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import basil_gp as bg
from basil_gp.app.run_dir import read_checkpoint

BASIL = shutil.which("basil", path=str(Path(sys.executable).parent)) or "basil"
PAPER_CARTPOLE = "if s[2] > -0.02 and s[3] > -0.30 then 1 else 0\n"
FAST = ["--population", "30", "--generations", "6", "--episodes", "3", "--test-episodes", "50",
        "--validation-episodes", "20", "--target", "1e9", "--quiet"]


def basil(*args, cwd=None, timeout=240):
    return subprocess.run([BASIL, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


@pytest.fixture
def policy_file(tmp_path):
    path = tmp_path / "cartpole.basil"
    path.write_text(PAPER_CARTPOLE)
    return path


def test_version():
    out = basil("--version")
    assert out.returncode == 0 and bg.__version__ in out.stdout


def test_eval_json_and_text(policy_file):
    out = basil("eval", policy_file, "--env", "CartPole-v1", "--episodes", "100", "--seed", "7",
                "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert set(data) == {"env", "episodes", "seed", "mean", "std", "min", "max", "solved"}
    expected = bg.evaluate([bg.parse(PAPER_CARTPOLE)], "CartPole-v1", episodes=100, seed=7)
    assert data["mean"] == pytest.approx(expected.mean())
    text = basil("eval", policy_file, "--env", "CartPole-v1", "--episodes", "20")
    assert text.returncode == 0 and "mean" in text.stdout and "solved" in text.stdout


def test_verify_and_simplify(tmp_path):
    path = tmp_path / "acrobot.basil"
    path.write_text("if s[3] < -4.00 and s[5] > -4.00 then 2\n"
                    "elif s[5] > 0.00 and s[4] < 0.50 and s[5] > 0.00 then 2\n"
                    "elif s[4] > -0.50 and s[3] > 0.00 then 0\nelse 0\n")
    out = basil("verify", path, "--env", "Acrobot-v1")
    assert out.returncode == 0 and "rule 2: duplicate predicate s[5] > 0.0" in out.stdout
    out = basil("simplify", path)
    assert out.returncode == 0
    assert out.stdout == ("if s[3] < -4.0 and s[5] > -4.0 then 2\n"
                          "elif s[5] > 0.0 and s[4] < 0.5 then 2\nelse 0\n")
    bad = tmp_path / "bad.basil"
    bad.write_text("if s[0] >= 1 then 2 else 0\n")
    out = basil("verify", bad)
    assert out.returncode == 1 and "unsupported operator '>='" in out.stdout and "^" in out.stdout


def test_export_python_acts_like_the_policy(policy_file, tmp_path):
    import numpy as np

    out = basil("export", policy_file, "--format", "python", "--env", "CartPole-v1")
    assert out.returncode == 0
    namespace: dict = {}
    exec(out.stdout, namespace)
    policy = bg.parse(PAPER_CARTPOLE)
    rng = np.random.default_rng(0)
    states = rng.normal(0, 0.3, size=(2000, 4)).astype(np.float32)
    states[:50, 2] = np.float32(-0.02)  # on the threshold itself
    assert all(namespace["act"](s) == policy.act(s) for s in states)
    doc = basil("export", policy_file, "--format", "json", "--env", "CartPole-v1")
    from basil_gp.language.export import from_json

    assert from_json(doc.stdout) == policy
    md = basil("export", policy_file, "--format", "markdown", "--env", "CartPole-v1")
    assert md.stdout.startswith("1. If `pole_angle > -0.02` and `pole_angular_velocity > -0.3`")


def test_evolve_writes_every_artefact_and_show_reads_them(tmp_path):
    out_dir = tmp_path / "run"
    out = basil("evolve", "CartPole-v1", "--seed", "1", "--out", out_dir, *FAST)
    assert out.returncode == 0, out.stderr
    assert "best policy" in out.stdout and "test return" in out.stdout
    for name in ("best.basil", "archive.json", "logbook.csv", "archive.png", "progress.png",
                 "report.md", "checkpoint.json", "config.json"):
        assert (out_dir / name).is_file(), name
    best = bg.parse((out_dir / "best.basil").read_text())
    assert bg.unparse(best) == (out_dir / "best.basil").read_text()
    archive = json.loads((out_dir / "archive.json").read_text())
    assert {"text", "fitness", "mean_return", "complexity", "descriptor", "cell"} <= set(
        archive["elites"][0])
    assert (out_dir / "logbook.csv").read_text().splitlines()[0].startswith("gen,nevals")
    shown = basil("show", out_dir, "--top", "3")
    assert shown.returncode == 0 and len(shown.stdout.splitlines()) == 4
    again = basil("evolve", "CartPole-v1", "--seed", "2", "--out", out_dir, *FAST)
    assert again.returncode == 2 and "already holds a CartPole-v1 run" in again.stderr


def test_evolve_with_no_elites_tested_tests_the_best_policy_alone(tmp_path):
    out_dir = tmp_path / "run"
    out = basil("evolve", "CartPole-v1", "--seed", "1", "--out", out_dir, *FAST,
                "--test-elites", "0")
    assert out.returncode == 0, out.stderr
    assert "test return" in out.stdout
    archive = json.loads((out_dir / "archive.json").read_text())
    assert archive["elites"] and not any("test" in e for e in archive["elites"])


def test_resume_after_sigkill_gives_the_uninterrupted_archive(tmp_path):
    args = ["--population", "60", "--generations", "14", "--episodes", "4",
            "--test-episodes", "20", "--validation-episodes", "20", "--target", "1e9",
            "--checkpoint-every", "2", "--quiet", "--seed", "5", "--improve", "2"]
    full = tmp_path / "full"
    assert basil("evolve", "Acrobot-v1", "--out", full, *args).returncode == 0
    cut = tmp_path / "cut"
    proc = subprocess.Popen([BASIL, "evolve", "Acrobot-v1", "--out", str(cut), *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        if (cut / "checkpoint.json").exists() and read_checkpoint(cut)["generation"] >= 4:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    state = read_checkpoint(cut)  # the last complete checkpoint survives, uncorrupted
    assert not state["finished"]
    leftovers = [p for p in os.listdir(cut) if p.endswith(".tmp")]
    for p in leftovers:  # a temporary file of an interrupted write may remain; harmless
        os.unlink(cut / p)
    resumed = basil("evolve", "--resume", cut, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    a = json.loads((full / "archive.json").read_text())
    b = json.loads((cut / "archive.json").read_text())
    assert a["elites"] == b["elites"]
    assert (full / "best.basil").read_text() == (cut / "best.basil").read_text()  # edits too


@pytest.mark.parametrize(
    "args, words",
    [
        (["eval", "{policy}", "--env", "CartPol-v1"], "unknown task id 'CartPol-v1'"),
        (["eval", "{missing}", "--env", "CartPole-v1"], "no such file"),
        (["eval", "{syntax}", "--env", "CartPole-v1"], "line 1, column 9"),
        (["eval", "{misfit}", "--env", "CartPole-v1"], "s[0] to s[3]"),
        (["evolve", "CartPole-v1", "--config", "{badkey}"], "unknown key 'populaton'"),
        (["evolve", "CartPole-v1", "--config", "{badvalue}"], "cxpb must be a number between"),
        (["evolve", "CartPole-v1", "--population", "0"], "population must be"),
        (["evolve", "--resume", "{corrupt}"], "is not valid"),
        (["evolve", "Pendulum-v1"], "Discrete action space"),
        (["show", "{tmp}"], "holds no archive.json"),
    ],
)
def test_user_errors_are_one_message_and_status_2(tmp_path, policy_file, args, words):
    files = {
        "policy": policy_file,
        "missing": tmp_path / "nope.basil",
        "syntax": tmp_path / "syntax.basil",
        "misfit": tmp_path / "misfit.basil",
        "badkey": tmp_path / "badkey.toml",
        "badvalue": tmp_path / "badvalue.toml",
        "corrupt": tmp_path / "corrupt",
        "tmp": tmp_path,
    }
    files["syntax"].write_text("if s[0] == 1 then 1 else 0\n")
    files["misfit"].write_text("if s[9] > 0 then 1 else 0\n")
    files["badkey"].write_text("populaton = 10\n")
    files["badvalue"].write_text("cxpb = 1.5\n")
    files["corrupt"].mkdir()
    (files["corrupt"] / "checkpoint.json").write_bytes(b"\x80\x04garbage")
    out = basil(*[a.format(**files) for a in args], cwd=tmp_path)
    assert out.returncode == 2, out
    assert "Traceback" not in out.stderr
    assert words in out.stderr
    assert out.stderr.count("\n") <= 6


def test_config_file_and_flags(tmp_path):
    config = tmp_path / "run.toml"
    config.write_text('population = 20\ngenerations = 2\nepisodes = 2\nlambda = 3.0\n'
                      'test-episodes = 10\nvalidation_episodes = 10\ntarget = 1e9\n')
    out = basil("evolve", "CartPole-v1", "--config", config, "--generations", "3",
                "--out", tmp_path / "r", "--quiet")
    assert out.returncode == 0, out.stderr
    saved = json.loads((tmp_path / "r" / "config.json").read_text())
    assert (saved["population"], saved["generations"], saved["lam"]) == (20, 3, 3.0)
