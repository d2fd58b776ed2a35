"""CLI commands for the artifact store: ``ls``, ``show``, ``describe``, ``merge``, ``gc``, ``verify``.

Thin layer over ``hcrmp_data.store``: parse, call, print. Every command takes ``--json`` and then
prints exactly one JSON document on stdout.
"""

from __future__ import annotations

from typing import Any

import click

from hcrmp_data.cli._common import Context, dumps_toml, emit_json, json_option
from hcrmp_data.errors import HcrmpError


@click.command("ls")
@click.argument("kind", required=False)
@json_option
@click.pass_obj
def ls_cmd(obj: Context, kind: str | None, as_json: bool) -> None:
    """List finished artifacts (optionally of one KIND), oldest first."""
    from hcrmp_data.store import Store

    store = Store(obj.home)
    artifacts = store.list(kind)
    if as_json:
        emit_json([_listing(a) for a in artifacts])
        return
    if not artifacts:
        click.echo(f"no {kind + ' ' if kind else ''}artifacts under {store.root}")
    else:
        rows = [[a.id, a.created or "-", _size(a.nbytes),
                 ", ".join(f"{t}={n:,}" for t, n in _row_counts(a).items()) or "-", ", ".join(a.inputs) or "-"]
                for a in artifacts]
        click.echo(_table(rows, ["ID", "CREATED", "SIZE", "ROWS", "INPUTS"]))
    idle = [t for t in store.temp_dirs() if not t.busy]
    if idle:
        click.echo(f"({len(idle)} unfinished build(s) in {store.tmp_root}: rerun to resume, or `hcrmp-data gc`)")


@click.command("show")
@click.argument("artifact_id", metavar="ID")
@json_option
@click.pass_obj
def show_cmd(obj: Context, artifact_id: str, as_json: bool) -> None:
    """Show one artifact: manifest, lineage tree and file sizes (ID may be a unique prefix or a path)."""
    from hcrmp_data.store import Store

    store = Store(obj.home)
    artifact = store.open(artifact_id)
    lineage = store.lineage(artifact)
    if as_json:
        emit_json({"artifact": artifact.id, "path": str(artifact.path), "kind": artifact.kind,
                   "bytes": artifact.nbytes, "files": artifact.files, "lineage": lineage,
                   "manifest": artifact.manifest})
    else:
        _echo_artifact(artifact, lineage)


@click.command("describe")
@click.argument("kind", metavar="KIND|ID")
@json_option
@click.pass_obj
def describe_cmd(obj: Context, kind: str, as_json: bool) -> None:
    """The dataset card of an artifact kind: each table's columns, types, units and frames."""
    from hcrmp_data.store import Store
    from hcrmp_data.store.card import dataset_card

    document = dataset_card(kind, Store(obj.home))
    kind, tables, artifact_id = document["kind"], document["tables"], document["artifact"]
    if as_json:
        emit_json(document)
        return
    if document["source"] == "registered":
        click.echo(f"{kind}: registered schema")
    else:
        click.echo(f"{kind}: read from {artifact_id} (no registered schema: no units or frames)")
    for table in tables:
        rows = f", {table['rows']:,} rows in {artifact_id}" if "rows" in table else ""
        about = f": {table['description']}" if table["description"] else ""
        click.echo(f"\ntable {table['name']}{rows}{about}")
        body = [[c["name"], c["type"], c["unit"] or "-", c["frame"] or "-", c["description"]]
                for c in table["columns"]]
        card = _table(body, ["COLUMN", "TYPE", "UNIT", "FRAME", "DESCRIPTION"])
        click.echo("\n".join("  " + line for line in card.splitlines()))


@click.command("merge")
@click.argument("sources", nargs=-1, required=True, metavar="SRC_HOME...")
@click.option("--allow-missing-inputs", is_flag=True,
              help="Accept artifacts whose inputs are in neither home (a partial store, e.g. checkpoints/).")
@click.option("--kind", "kinds", multiple=True, metavar="KIND",
              help="Copy only artifacts of this kind (repeatable), e.g. --kind checkpoint --kind hints --kind kb "
                   "to take the shipped checkpoints but evaluate them yourself.")
@json_option
@click.pass_obj
def merge_cmd(obj: Context, sources: tuple[str, ...], allow_missing_inputs: bool, kinds: tuple[str, ...],
              as_json: bool) -> None:
    """Copy the artifacts of other homes (e.g. the shards of `repro --shard i/n`) into this one.

    \b
    Example, after `hcrmp-data --home shard1 repro --profile paper --shard 1/2` (and 2/2 elsewhere):
      hcrmp-data --home merged merge shard1 shard2
      hcrmp-data --home merged repro --profile paper     # finds every stage, writes the report
    Each artifact is verified before it is copied; ids already here are kept, except a pruned copy
    (the shipped checkpoints/ leave out optimizer state), which a whole one fills in. --json prints
    {"copied": [ids], "same": [ids], "differs": [ids], "filled": [ids]} (differs: same id, other
    bytes: another platform).
    """
    from hcrmp_data.store import Store
    from hcrmp_data.store.merge import merge_stores

    only = {a.id for src in sources for a in Store(src).list() if a.kind in kinds} if kinds else None
    report = merge_stores(Store(obj.home), list(sources), allow_missing_inputs=allow_missing_inputs, only=only)
    if as_json:
        emit_json(report.to_dict())
        return
    filled = f", filled in {len(report.filled)} pruned" if report.filled else ""
    click.echo(f"copied {len(report.copied)}, already here {len(report.same)}{filled} into {obj.home}")
    for artifact_id in report.differs:
        click.echo(f"warning: {artifact_id} is here with other bytes (built on another platform?); kept this "
                   "side's copy", err=True)


@click.command("gc")
@click.option("--unreachable", is_flag=True, help="Also remove artifacts no kept root was built from.")
@click.option("--keep", "keep", multiple=True, metavar="ID", help="Keep this artifact and its inputs (repeatable).")
@click.option("--keep-lock", "keep_locks", multiple=True, type=click.Path(dir_okay=False), metavar="FILE",
              help="Keep every artifact pinned in this lock file (repeatable).")
@click.option("--keep-latest/--no-keep-latest", default=True, show_default=True,
              help="Treat the latest artifact of each kind as a root.")
@click.option("--dry-run", is_flag=True, help="Report what would be removed; remove nothing.")
@json_option
@click.pass_obj
def gc_cmd(obj: Context, unreachable: bool, keep: tuple[str, ...], keep_locks: tuple[str, ...], keep_latest: bool,
           dry_run: bool, as_json: bool) -> None:
    """Remove unfinished builds; with --unreachable, artifacts that no kept root needs."""
    from hcrmp_data.store import Store
    from hcrmp_data.store.gc import gc

    if (keep or keep_locks) and not unreachable:
        raise HcrmpError("gc: --keep and --keep-lock choose roots for --unreachable; add --unreachable")
    report = gc(Store(obj.home), unreachable=unreachable, keep=keep, keep_locks=keep_locks, keep_latest=keep_latest,
                dry_run=dry_run)
    if as_json:
        emit_json(report.to_dict())
        return
    verb = "would remove" if dry_run else "removed"
    for temp in report.removed_temp:
        click.echo(f"{verb} unfinished build {temp['id']} ({_size(temp['bytes'])})")
    for busy in report.busy_temp:
        click.echo(f"skipped {busy}: being built right now")
    for entry in report.removed_artifacts:
        click.echo(f"{verb} {entry['artifact']} ({_size(entry['bytes'])})")
    if unreachable:
        click.echo(f"kept {len(report.kept)} artifact(s) reachable from {len(report.roots)} root(s)")
    click.echo(f"{verb} {_size(report.freed_bytes)} in total")


@click.command("verify")
@click.argument("target", required=False, metavar="[ID|PATH|ROOT]")
@click.option("--lock", "lock", type=click.Path(dir_okay=False), default=None,
              help="Compare ids and hashes to this lock file.")
@click.option("--write-lock", "write_lock_path", type=click.Path(dir_okay=False), default=None,
              help="After a clean verify, pin the checked artifacts in this lock file.")
@click.option("--allow-missing-inputs", is_flag=True, help="Warn, not fail, when an input artifact is absent.")
@click.option("--strict-platform", is_flag=True,
              help="Fail also when a platform-dependent artifact differs from the lock on another platform.")
@json_option
@click.pass_obj
def verify_cmd(obj: Context, target: str | None, lock: str | None, write_lock_path: str | None,
               allow_missing_inputs: bool, strict_platform: bool, as_json: bool) -> None:
    """Recheck content hashes, ids and lineage of one artifact, everything under ROOT, or the store."""
    from hcrmp_data.store import Store
    from hcrmp_data.store.verify import verify, write_lock

    report = verify(target, Store(obj.home), lock=lock, allow_missing_inputs=allow_missing_inputs,
                    strict_platform=strict_platform)
    written = None
    if write_lock_path is not None and report.ok:
        written = str(write_lock(report, write_lock_path))
    if as_json:
        document = report.to_dict()
        document["lock_written"] = written
        emit_json(document)
    else:
        _echo_verify_report(report, written)
    if not report.ok:
        failures = report.failures()
        more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
        raise HcrmpError(f"verify failed: {failures[0]}{more}")


def register(group: click.Group) -> None:
    """Add this area's commands to the top-level group."""
    for command in (ls_cmd, show_cmd, describe_cmd, merge_cmd, gc_cmd, verify_cmd):
        group.add_command(command)


# -- output helpers: sizes, tables, the lineage tree, the text reports -------------------------------


def _size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{n} B"


def _row_counts(artifact: Any) -> dict[str, int]:
    return {name: artifact.rows(name) for name in artifact.tables}


def _listing(artifact: Any) -> dict[str, Any]:
    return {
        "artifact": artifact.id,
        "kind": artifact.kind,
        "path": str(artifact.path),
        "created": artifact.created,
        "format_version": artifact.format_version,
        "impl_version": artifact.impl_version,
        "determinism": artifact.determinism,
        "bytes": artifact.nbytes,
        "rows": _row_counts(artifact),
        "inputs": list(artifact.inputs),
        "content_hash": artifact.manifest.get("content_hash"),
    }


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join(fmt.format(*r).rstrip() for r in [header, *rows])


def _lineage_lines(node: dict[str, Any], prefix: str = "", last: bool = True, root: bool = True) -> list[str]:
    label = node["artifact"] + (f"  ({node['created']})" if node["present"] else "  (missing from this store)")
    lines = [label if root else prefix + ("└─ " if last else "├─ ") + label]
    child_prefix = "" if root else prefix + ("   " if last else "│  ")
    for i, child in enumerate(node["inputs"]):
        lines.extend(_lineage_lines(child, child_prefix, i == len(node["inputs"]) - 1, root=False))
    return lines


def _echo_artifact(artifact: Any, lineage: dict[str, Any]) -> None:
    """``show``'s text: the manifest's key facts, the config as TOML, the files and the lineage tree."""
    m = artifact.manifest
    created = m.get("created") or {}
    versions = f"format {artifact.format_version}, impl {artifact.impl_version}"
    click.echo(f"{artifact.id}  ({artifact.kind}, {versions})")
    click.echo(f"  path         {artifact.path}")
    click.echo(f"  created      {created.get('time')} on {created.get('host')}")
    click.echo(f"  determinism  {artifact.determinism}   platform {(m.get('platform') or {}).get('key')}")
    click.echo(f"  content      {m.get('content_hash')}")
    click.echo(f"  size         {_size(artifact.nbytes)} in {len(artifact.files)} file(s)")
    click.echo("config:")
    config_text = dumps_toml(artifact.config).rstrip("\n")
    click.echo("\n".join("  " + line if line else "" for line in config_text.splitlines()) or "  (empty)")
    click.echo("files:")
    rows = [[f["path"], _size(int(f["bytes"])), f"{f['rows']:,} rows" if "rows" in f else ""]
            for f in artifact.files]
    click.echo("\n".join("  " + line for line in _table(rows, ["PATH", "SIZE", "ROWS"]).splitlines()))
    if artifact.summary:
        click.echo("summary:")
        for key, value in artifact.summary.items():
            click.echo(f"  {key}: {value}")
    click.echo("lineage:")
    click.echo("\n".join("  " + line for line in _lineage_lines(lineage)))


def _echo_verify_report(report: Any, written: str | None) -> None:
    """``verify``'s text: one line per artifact with its problems, then the lock's tally and the verdict."""
    for check in report.checks:
        status = "ok  " if check.ok else "FAIL"
        lock_note = f"  lock: {check.lock}" if check.lock else ""
        click.echo(f"{status} {check.id}  ({check.determinism or '?'}){lock_note}")
        for problem in check.problems:
            click.echo(f"       {problem.file + ': ' if problem.file else ''}{problem.message}")
        for warning in check.warnings:
            click.echo(f"       warning: {warning}")
        if check.lock in ("metric-match", "platform-differs", "metric-mismatch", "mismatch"):
            click.echo(f"       {check.lock_detail}")
    for missing in report.missing:
        click.echo(f"FAIL {missing}  in the lock but not found")
    if report.lock_path:
        doc = report.to_dict()["lock"]
        click.echo(f"lock {report.lock_path}: {len(doc['match']['exact'])} exact match, "
                   f"{len(doc['match']['platform'])} platform-dependent match, "
                   f"{len(doc['metric_match'])} within the locked metrics on another platform, "
                   f"{len(doc['platform_differs'])} differ on another platform (allowed), "
                   f"{len(doc['metric_mismatch'])} outside the locked metrics, "
                   f"{len(doc['mismatch'])} mismatch, {len(doc['missing'])} missing")
    click.echo(f"verified {len(report.checks)} artifact(s): {'all ok' if report.ok else 'FAILED'}")
    if written:
        click.echo(f"wrote lock file {written}")
