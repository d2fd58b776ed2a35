"""Reference checkpoints: a profile's trained checkpoints, shipped in ``checkpoints/`` as a small store.

``checkpoints/`` is a home holding only what evaluation needs without training: every checkpoint of
a profile run, the hints artifacts they replay and the KB those name. Their own inputs (the
rollouts) are left out; a run rebuilds them, and their ids come out the same, so the checkpoints are
found instead of trained::

    hcrmp-data --home H merge --allow-missing-inputs checkpoints
    hcrmp-data --home H repro --profile smoke        # rollouts, top-up, eval, report; no training

Write it (and the profile's lock file from the same run) with ``make reference``, i.e.
``python -m hcrmp_data.pipelines.reference --profile smoke --out checkpoints --lock pipelines/smoke.lock``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

from hcrmp_data.store import Store
from hcrmp_data.store.merge import _make_writable, merge_stores

INDEX_FILE = "index.json"  # {"profile": NAME, "checkpoints": {stage: id}}


def reference_ids(store: Store, artifacts: dict[str, str]) -> list[str]:
    """The checkpoints of a run's ``{stage: id}`` and the hints and KB artifacts they name."""
    wanted: list[str] = []
    for stage, aid in artifacts.items():
        if stage.startswith("train/"):
            checkpoint = store.open(aid)
            hints = [i for i in checkpoint.inputs if i.startswith("hints-")]
            kbs = {i for h in hints for i in store.open(h).inputs if i.startswith("kb-")}
            for ref in (*sorted(kbs), *hints, *(i for i in checkpoint.inputs if i.startswith("kb-")), aid):
                if ref not in wanted:
                    wanted.append(ref)
    return wanted


def ship(home: str | Path, artifacts: dict[str, str], profile: str, out: str | Path) -> list[str]:
    """Copy the reference artifacts of a finished run under ``home`` into ``out``, replacing what was there."""
    old = Store(out).root
    if old.is_dir():
        _make_writable(old)
        shutil.rmtree(old)
    ids = reference_ids(Store(home), artifacts)
    merge_stores(Store(out), [home], only=set(ids))
    index = {"profile": profile, "checkpoints": {s: a for s, a in artifacts.items() if s.startswith("train/")}}
    (Path(out) / INDEX_FILE).write_text(json.dumps(index, indent=2, sort_keys=True) + "\n")
    return ids


def main(argv: list[str] | None = None) -> None:
    """Run ``--profile`` in a fresh home and ship its checkpoints to ``--out``."""
    from hcrmp_data.pipelines.config import load_profile
    from hcrmp_data.pipelines.runner import run_profile

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="smoke")
    parser.add_argument("--out", default="checkpoints")
    parser.add_argument("--lock", default=None, help="also pin every artifact of the run in this lock file")
    args = parser.parse_args(argv)
    profile, _ = load_profile(args.profile)
    with tempfile.TemporaryDirectory() as home:
        result = run_profile(home, profile)
        ids = ship(home, result.artifacts, profile.name, args.out)
        if args.lock:
            from hcrmp_data.store.verify import verify, write_lock

            write_lock(verify(home, Store(home)), Path(args.lock))
        _make_writable(Path(home))
    print(f"shipped {len(ids)} artifacts of profile {profile.name} into {args.out}"
          + (f"; wrote {args.lock}" if args.lock else ""))


if __name__ == "__main__":
    main()
