"""Reference checkpoints: profile runs' trained checkpoints, shipped in ``checkpoints/`` as a small store.

``checkpoints/`` is a home holding, per shipped profile, what its tables need without training:
every checkpoint, the hints artifacts they replay (the top-ups too) and the KB those name, the eval
artifacts the report reads, and the report (read ``artifacts/report/<id>/report.md`` as it is).
Both are pruned (``store.prune``): a checkpoint's optimizer state, two thirds of its bytes and needed
only to resume training, and an evaluation's per-step log, which the report does not read, are left
out. So are the rollouts; a run rebuilds them, and their ids come out the same, so the rest is found,
not rebuilt::

    hcrmp-data --home H merge --allow-missing-inputs checkpoints
    hcrmp-data --home H repro --profile smoke        # rebuilds the rollouts, finds everything else

Write it (and the profile's lock file from the same run) with ``make reference``, i.e.
``python -m hcrmp_data.pipelines.reference --profile smoke --out checkpoints --lock pipelines/smoke.lock``;
``--from-home H`` ships a run already finished in ``H`` (paper-lite takes hours) instead of running it,
and ``--shard i/n`` (repeatable) ships just those finished shards' cells, whole cells only.
``--withdraw`` takes a profile's entry out (with the artifacts no other profile ships) when a change
to training means the code no longer reproduces it.
Each profile's entry is replaced on its own; the other profiles' artifacts stay.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import tempfile
from pathlib import Path

from hcrmp_data.store import Store
from hcrmp_data.store.merge import _make_writable, merge_stores
from hcrmp_data.store.prune import prune

INDEX_FILE = "index.json"  # {"profiles": {NAME: {stage: id}}}: the train/, top-up/, eval/ and report stages
SHIPPED_PREFIXES = ("train/", "top-up/", "eval/", "report")
PRUNED_TRAINING = "optimizer and RNG state, needed only to resume training; left out of the shipped copy"
PRUNED_STEPS = "the evaluation's per-step log, which the report does not read; left out of the shipped copy"


def read_index(out: str | Path) -> dict[str, dict[str, str]]:
    """``{profile: {stage: id}}`` of what ``out`` ships (empty when nothing is)."""
    file = Path(out) / INDEX_FILE
    return dict(json.loads(file.read_text())["profiles"]) if file.is_file() else {}


def reference_ids(store: Store, artifacts: dict[str, str]) -> list[str]:
    """The shipped stages of a run's ``{stage: id}`` and every hints and KB artifact they name, inputs first."""
    wanted: list[str] = []

    def add(aid: str) -> None:
        if aid in wanted:
            return
        for ref in store.open(aid).inputs:
            if ref.startswith(("hints-", "kb-")):
                add(ref)
        wanted.append(aid)

    for stage, aid in artifacts.items():
        if stage.startswith(SHIPPED_PREFIXES):
            add(aid)
    return wanted


def ship(home: str | Path, artifacts: dict[str, str], profile: str, out: str | Path) -> list[str]:
    """Copy the reference artifacts of a finished run under ``home`` into ``out``, in place of that profile's."""
    out = Path(out)
    index = read_index(out)
    index.pop(profile, None)
    source = Store(home)
    ids = reference_ids(source, artifacts)
    target = Store(out)
    replaced = _replaced_copies(target, source, ids, index)  # refuses before anything is deleted
    _remove_unreferenced(target, index, keep=set(ids))
    for aid in replaced:
        _delete(target.path_for(aid))
    merge_stores(target, [home], only=set(ids))
    for aid in ids:
        artifact = target.open(aid)
        if artifact.kind == "checkpoint":
            files = {"policy/training.safetensors": PRUNED_TRAINING}
        elif artifact.kind == "eval":
            files = dict.fromkeys(artifact.manifest["tables"]["steps"]["files"], PRUNED_STEPS)
        else:
            continue
        prune(artifact.path, {rel: why for rel, why in files.items() if (artifact.path / rel).is_file()})
    index[profile] = {s: a for s, a in artifacts.items() if s.startswith(SHIPPED_PREFIXES)}
    _write_index(out, index)
    return ids


def withdraw(profile: str, out: str | Path) -> list[str]:
    """Take a profile's entry out of ``out`` (its run no longer matches the code); returns the removed ids."""
    out = Path(out)
    index = read_index(out)
    if index.pop(profile, None) is None:
        raise SystemExit(f"{out}: ships no profile {profile!r} (it ships {', '.join(sorted(read_index(out)))})")
    removed = _remove_unreferenced(Store(out), index, keep=set())
    _write_index(out, index)
    return removed


def _remove_unreferenced(target: Store, index: dict[str, dict[str, str]], keep: set[str]) -> list[str]:
    """Delete every artifact of ``target`` that no profile of ``index`` ships and ``keep`` does not name."""
    keep = keep | {i for stages in index.values() for i in reference_ids(target, stages)}
    removed = []
    for artifact in target.list():
        if artifact.id not in keep:
            _delete(artifact.path)
            removed.append(artifact.id)
    return removed


def _replaced_copies(target: Store, source: Store, ids: list[str], index: dict[str, dict[str, str]]) -> list[str]:
    """The shipped copies that this run rebuilt with other content, to be deleted so that its own replace them.

    Same id, other content: a platform-class artifact (FAISS retrieval, torch weights) rebuilt on a
    machine of another ISA level. Kept, the run's checkpoints would name inputs whose hashes are not the
    shipped ones. A copy another shipped profile also names cannot be swapped under it: re-ship that one.
    """
    others = {i for stages in index.values() for i in reference_ids(target, stages)}
    replaced = []
    for aid in ids:
        if not target.exists(aid):
            continue
        if target.open(aid).manifest.get("content_hash") == source.open(aid).manifest.get("content_hash"):
            continue
        if aid in others:
            names = sorted(p for p, stages in index.items() if aid in reference_ids(target, stages))
            raise SystemExit(f"{target.home}: {aid} was rebuilt with other content (another platform?) and profile(s) "
                             f"{', '.join(names)} ship the old copy; re-ship them on this machine too")
        replaced.append(aid)
    return replaced


def write_run_lock(home: str | Path, artifacts: dict[str, str], path: Path) -> Path:
    """Pin the run's own artifacts (every stage's id) in ``path``: with ``--from-home`` the home may hold
    other runs' artifacts too, which the profile's lock must not name."""
    from hcrmp_data.store.verify import verify, write_lock

    report = verify(str(home), Store(home))
    run = set(artifacts.values())
    return write_lock(dataclasses.replace(report, checks=[c for c in report.checks if c.id in run]), path)


def _delete(path: Path) -> None:
    """Remove a shipped artifact directory (its copies are read-only)."""
    _make_writable(path)
    shutil.rmtree(path)


def _write_index(out: Path, index: dict[str, dict[str, str]]) -> None:
    (out / INDEX_FILE).write_text(json.dumps({"profiles": index}, indent=2, sort_keys=True) + "\n")


def main(argv: list[str] | None = None) -> None:
    """Run ``--profile`` in a fresh home (or find it finished in ``--from-home``) and ship it to ``--out``."""
    from hcrmp_data.pipelines.config import load_profile
    from hcrmp_data.pipelines.runner import Shard, run_profile

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="smoke")
    parser.add_argument("--out", default="checkpoints")
    parser.add_argument("--lock", default=None, help="also pin every artifact of the run in this lock file")
    parser.add_argument("--from-home", default=None,
                        help="a home where the profile already ran to the end (its stages are found, not rerun)")
    parser.add_argument("--shard", action="append", default=[], metavar="I/N",
                        help="ship only these shards' cells (repeatable; with --from-home, where they finished)")
    parser.add_argument("--withdraw", action="store_true",
                        help="remove --profile's entry from --out instead (a run the code no longer reproduces)")
    args = parser.parse_args(argv)
    if args.withdraw:
        removed = withdraw(args.profile, args.out)
        print(f"withdrew profile {args.profile} from {args.out}: removed {len(removed)} artifacts")
        return
    profile, _ = load_profile(args.profile)
    with tempfile.TemporaryDirectory() as scratch:
        home = Path(args.from_home) if args.from_home else Path(scratch)
        artifacts: dict[str, str] = {}
        for shard in [Shard.parse(text) for text in args.shard] or [None]:
            artifacts.update(run_profile(home, profile, shard=shard).artifacts)
        ids = ship(home, artifacts, profile.name, args.out)
        if args.lock:
            write_run_lock(home, artifacts, Path(args.lock))
        _make_writable(Path(scratch))
    print(f"shipped {len(ids)} artifacts of profile {profile.name} into {args.out}"
          + (f"; wrote {args.lock}" if args.lock else ""))


if __name__ == "__main__":
    main()
