"""Journeys J3 and J5 as a user runs them: `linecal bench` and `linecal train` as subprocesses
from an empty temporary folder, reading only what the commands write and print.

J5 needs the `rl` extra (Stable-Baselines3 + torch); without it, `linecal train` must say so in
one line and exit non-zero, which is checked instead.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

# the command installed beside this interpreter (its venv has, or lacks, the rl extra), not the
# first one on PATH
_BESIDE = Path(sys.executable).with_name("linecal")
LINECAL = str(_BESIDE) if _BESIDE.is_file() else (shutil.which("linecal") or "linecal")
HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None


def linecal(cwd: Path, *argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([LINECAL, *argv], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def test_j3_bench_compares_policies_from_the_same_start_states(tmp_path):
    done = linecal(tmp_path, "bench", "--policies", "thesis,jacobian", "--episodes", "3", "--seed", "7",
                   "--points", "4", "--workers", "1", "--json", "bench.json", "--plot", "bench.png",
                   "--no-progress")
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    result = json.loads((tmp_path / "bench.json").read_text())
    assert (tmp_path / "bench.png").stat().st_size > 10_000  # a real plot, not an empty canvas
    episodes = result["episodes"]
    assert {e["policy"] for e in episodes} == {"thesis", "jacobian"}
    starts = {p: sorted((e["index"], e["point"], e["roll_deg"]) for e in episodes if e["policy"] == p)
              for p in ("thesis", "jacobian")}
    assert starts["thesis"] == starts["jacobian"]  # the same start states for every policy
    # The Jacobian servo uses the readings' full geometry: it needs fewer moves than the thesis's
    # axis-by-axis probing on every start both accepted (docs/BENCHMARKS.md: median 2 vs 10+).
    moves = {(e["policy"], e["index"]): e["moves"] for e in episodes if e["success"]}
    both = [i for (_, i) in moves if ("thesis", i) in moves and ("jacobian", i) in moves]
    assert both, "no start state accepted by both policies"
    assert sum(moves[("jacobian", i)] for i in both) < sum(moves[("thesis", i)] for i in both)
    for name in ("thesis", "jacobian"):
        assert name in done.stdout  # the printed comparison table names each policy


@pytest.mark.skipif(HAS_SB3, reason="checks the message shown when the rl extra is missing")
def test_j5_train_without_the_rl_extra_says_how_to_install_it(tmp_path):
    done = linecal(tmp_path, "train", "--out", "model.zip", "--steps", "200")
    assert done.returncode != 0
    assert "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "rl" in done.stderr, done.stderr
    assert not (tmp_path / "model.zip").exists()


@pytest.mark.skipif(not HAS_SB3, reason="needs the rl extra: pip install -e '.[rl]'")
def test_j5_train_then_bench_the_trained_policy(tmp_path):
    trained = linecal(tmp_path, "train", "--out", "model.zip", "--steps", "300", "--seed", "3", "--num-envs", "8",
                      "--cell-draws", "1", timeout=600)
    assert trained.returncode == 0, trained.stderr
    info = json.loads((tmp_path / "model.json").read_text())
    assert info["training"]["steps"] >= 300
    done = linecal(tmp_path, "bench", "--policies", "learned,jacobian", "--model", "model.zip",
                   "--episodes", "2", "--seed", "7", "--points", "4", "--workers", "1", "--json", "bench.json",
                   "--no-progress")
    assert done.returncode == 0, done.stderr
    episodes = json.loads((tmp_path / "bench.json").read_text())["episodes"]
    assert {e["policy"] for e in episodes} == {"learned", "jacobian"}
    assert all(e["moves"] >= 1 for e in episodes if e["policy"] == "learned")  # the model really acted


@pytest.mark.skipif(not HAS_SB3, reason="needs the rl extra: pip install -e '.[rl]'")
def test_j5_train_shows_progress_states_its_seed_and_resumes_after_ctrl_c(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    argv = [LINECAL, "train", "--out", "model.zip", "--steps", "400", "--seed", "4", "--checkpoint-every", "100",
            "--algorithm", "SAC", "--num-envs", "2", "--cell", "default", "--cell-draws", "1"]
    first = subprocess.Popen(argv, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    folder = tmp_path / "model_checkpoints"
    deadline = time.monotonic() + 300
    while not (folder.is_dir() and any(folder.glob("step_*.json"))) and first.poll() is None:
        assert time.monotonic() < deadline, "no checkpoint within 300 s"
        time.sleep(0.2)
    first.send_signal(signal.SIGINT)  # Ctrl-C
    out, err = first.communicate(timeout=120)
    assert first.returncode == 3, err
    assert "seed 4" in out and '"seed": 4' in out  # seed and config, before training starts
    assert "training" in err and "/400" in err  # the progress bar
    last = err.strip().splitlines()[-1]
    assert "Traceback" not in err and "interrupted after" in last and "--resume" in last, err
    interrupted_at = int(last.split("interrupted after ")[1].split()[0])
    assert 100 <= interrupted_at < 400 and not (tmp_path / "model.zip").exists()
    saved = json.loads((folder / f"step_{interrupted_at:09d}.json").read_text())
    assert saved["steps_done"] == interrupted_at and saved["config"]["seed"] == 4

    second = linecal(tmp_path, "train", "--out", "model.zip", "--resume", "model_checkpoints", "--no-progress",
                     timeout=600)
    assert second.returncode == 0, second.stderr
    assert f"from step {interrupted_at}" in second.stdout and "seed 4" in second.stdout
    assert second.stderr.count("/400") == 0  # --no-progress
    info = json.loads((tmp_path / "model.json").read_text())["training"]
    assert info["steps"] == 400 and info["seed"] == 4 and info["config"]["seed"] == 4
    assert info["resumed_from"][-1]["steps_done"] == interrupted_at
    assert info["episodes"] > len(saved["outcomes"]) > 0  # counted on from the checkpoint's episodes
