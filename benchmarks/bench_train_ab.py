"""Training throughput of this tree beside another revision's, side by side in one run (refactors' 10% rule).

A refactor of the learner must keep end-to-end training throughput within 10% of before, in the
experiments' configuration. This times ``train_checkpoint`` (what ``hcrmp-data train`` runs: DEFAULT_PPO,
4 envs in spawned workers, a checkpoint per update) for ``--methods`` on one cell, alternating the two
trees round by round so that a load change on a shared machine hits both. The other revision is checked
out as a git worktree; the env's built C kernels are copied into it when ``_native.c`` is the same in
both (else the run stops: the old tree would time the slower Python kernels). The hints for hcrmp are
built once by ``bench_train_sumo.build_hints`` (hash-embedder KB, 10 scripted episodes, surrogate hints).

``same_weights`` says, per round, whether the two trees trained the same weights bit for bit.
Figures per run, as in bench_train_sumo.py: ``steps_per_s`` (collection + update, as ``ppo.train`` times
each update) and ``end_to_end_steps_per_s`` (env steps / ``wall_s``). Ratios are after / before of the
medians over rounds.

    python benchmarks/bench_train_ab.py --before REV [--rounds 3] [--updates 8] [--methods ppo,hcrmp]
        [--scenario overtaking] [--density medium] [--out FILE]
"""

from __future__ import annotations

import argparse
import filecmp
import hashlib
import json
import multiprocessing as mp
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FIGURES = ("steps_per_s", "end_to_end_steps_per_s")
CHILD = ("import sys; sys.path.insert(0, sys.argv[1]); import bench_train_ab as b; "
         "b.child(*sys.argv[2:8], int(sys.argv[8]))")


def child(tree: str, method: str, home: str, hints: str, scenario: str, density: str, steps: int) -> None:
    """One timed training with the code of ``tree`` (its path is first on sys.path); prints one JSON line."""
    import hcrmp_data

    assert Path(hcrmp_data.__file__).resolve().is_relative_to(Path(tree).resolve()), hcrmp_data.__file__
    import hcrmp_data.rl.ppo  # noqa: F401  (torch imported before the clock starts)
    from hcrmp_data.rl.config import TrainConfig
    from hcrmp_data.rl.methods import get_method

    try:
        from hcrmp_data.rl.train_stage import train_checkpoint
    except ImportError:  # revisions before the stage split
        from hcrmp_data.rl.stage import train_checkpoint  # type: ignore[no-redef]

    scm = {"preseed": True} if get_method(method).needs_hints else {}
    config = TrainConfig(method=method, scenario=scenario, density=density, steps=steps, seed=0, scm=scm)
    rows: list[Any] = []
    result = train_checkpoint(home, config, hints if get_method(method).needs_hints else None,
                              progress=lambda row, shares: rows.append(row))
    assert result.created, "a fresh home trains from scratch"
    s = result.summary
    seconds = sum(rows[0].env_steps / r.steps_per_s for r in rows)
    print(json.dumps({"env_steps": s["env_steps"], "steps_per_s": s["env_steps"] / seconds,
                      "end_to_end_steps_per_s": s["env_steps"] / s["wall_s"], "wall_s": s["wall_s"],
                      "checkpoint": result.artifact.id, "weights_sha256": hashlib.sha256(
                          (result.artifact.path / "policy" / "model.safetensors").read_bytes()).hexdigest()}))


def _build_hints(home: str, scenario: str, density: str, queue: Any) -> None:
    sys.path.insert(0, str(HERE))
    from bench_train_sumo import build_hints

    build_hints(home, scenario, density, queue)


def worktree(rev: str, root: Path) -> Path:
    """``rev`` checked out under ``root``, with this tree's built C kernels when their source is the same."""
    target = root / "before"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(target), rev], check=True,
                   capture_output=True)
    native = ROOT / "hcrmp_data" / "sim"
    if not filecmp.cmp(native / "_native.c", target / "hcrmp_data" / "sim" / "_native.c", shallow=False):
        raise SystemExit(f"{rev}: hcrmp_data/sim/_native.c differs; build its kernels there and time it by hand")
    for built in native.glob("_native*.so"):
        shutil.copy2(built, target / "hcrmp_data" / "sim" / built.name)
    return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="the git revision to compare with (e.g. HEAD, main~1)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--updates", type=int, default=8, help="PPO updates per run (of 4 x 256 env steps)")
    parser.add_argument("--methods", default="ppo,hcrmp")
    parser.add_argument("--scenario", default="overtaking")
    parser.add_argument("--density", default="medium")
    parser.add_argument("--out", default=None, help="also write the JSON summary here")
    args = parser.parse_args()
    methods = args.methods.split(",")
    steps = args.updates * 1024
    root = Path(tempfile.mkdtemp(prefix="bench-train-ab-"))
    try:
        trees = {"before": worktree(args.before, root), "after": ROOT}
        base = root / "base"
        ctx = mp.get_context("spawn")
        queue = ctx.Queue()
        proc = ctx.Process(target=_build_hints, args=(str(base), args.scenario, args.density, queue))
        proc.start()
        hints = queue.get()
        proc.join()
        runs: dict[str, list[dict[str, Any]]] = {f"{side}/{m}": [] for side in trees for m in methods}
        load_before = os.getloadavg()
        for r in range(args.rounds):
            for side, tree in trees.items():
                for method in methods:
                    home = root / f"{side}-{method}-{r}"
                    shutil.copytree(base, home)
                    env = {**os.environ, "PYTHONPATH": str(tree)}
                    argv = [str(HERE), str(tree), method, str(home), hints["hints"], args.scenario, args.density,
                            str(steps)]
                    out = subprocess.run([sys.executable, "-c", CHILD, *argv], env=env, cwd=tree, capture_output=True,
                                         text=True)
                    if out.returncode:
                        raise SystemExit(f"{side}/{method} failed:\n{out.stderr[-3000:]}")
                    runs[f"{side}/{method}"].append(json.loads(out.stdout.strip().splitlines()[-1]))
                    shutil.rmtree(home, ignore_errors=True)
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(root / "before")],
                       capture_output=True)
        shutil.rmtree(root, ignore_errors=True)
    medians = {k: {f: statistics.median(r[f] for r in rs) for f in FIGURES} for k, rs in runs.items()}
    summary = {
        "benchmark": __doc__.splitlines()[0], "before": args.before,
        "after": subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True,
                                text=True).stdout.strip(),
        "cell": f"{args.scenario}/{args.density}", "env_steps": steps, "rounds": args.rounds,
        "ratios_after_over_before": {m: {f: medians[f"after/{m}"][f] / medians[f"before/{m}"][f] for f in FIGURES}
                                     for m in methods},
        "same_weights": {m: [a["weights_sha256"] == b["weights_sha256"] for a, b in
                             zip(runs[f"before/{m}"], runs[f"after/{m}"], strict=True)] for m in methods},
        "medians": medians, "runs": runs,
        "load_average": {"before": load_before, "after": os.getloadavg()}, "when": time.strftime("%Y-%m-%d %H:%M"),
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
    }
    text = json.dumps(summary, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
