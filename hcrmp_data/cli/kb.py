"""CLI commands for the kb area: ``build-kb``, ``kb search``, ``kb eval``.

Thin layer over ``hcrmp_data.kb``: parse, call, print. Heavy imports (faiss, torch) happen inside the
commands so that ``hcrmp-data --help`` stays instant.
"""

from __future__ import annotations

from typing import Any

import click

from hcrmp_data.cli._common import Context, config_options, emit_artifact, emit_json, json_option
from hcrmp_data.kb.build import KbBuildConfig
from hcrmp_data.kb.embedders import EMBEDDERS

EMBEDDER_CHOICE = click.Choice(list(EMBEDDERS))


def _embedder_flags(fn: Any) -> Any:
    """Options that reach the embedder; each overrides the --config/--set value when given."""
    fn = click.option(
        "--openai-model", default=None, help="openai embedder: model name (default text-embedding-ada-002)."
    )(fn)
    fn = click.option(
        "--openai-base-url",
        default=None,
        help="openai embedder: server root up to /v1 (default https://api.openai.com/v1). "
        "The key is read from $OPENAI_API_KEY only.",
    )(fn)
    fn = click.option("--hash-dim", type=int, default=None, help="hash/hybrid embedder: buckets (1024).")(fn)
    return fn


def register(group: click.Group) -> None:
    """Add this area's commands to the top-level group."""
    group.add_command(build_kb_command)
    group.add_command(kb_group)


@click.command("build-kb")
@click.option("--corpus", default=None, help="Corpus folder (with passages/*.jsonl) or one JSONL file [kb].")
@click.option("--embedder", type=EMBEDDER_CHOICE, default=None, help="Embedder for the vectors [minilm].")
@_embedder_flags
@config_options(KbBuildConfig, section="kb", flags={name: name for name in (
    "corpus", "embedder", "hash_dim", "openai_base_url", "openai_model")})
@json_option
@click.pass_obj
def build_kb_command(obj: Context, config: KbBuildConfig, as_json: bool) -> None:
    """Embed the regulatory corpus and write a KB artifact (FAISS index + passages + manifest).

    \b
    Same corpus and embedder => same artifact id (a rerun does nothing):
      hcrmp-data build-kb --corpus kb/ --embedder minilm --json
    """
    from hcrmp_data.kb.build import build_kb

    result = build_kb(obj.home, config)
    if as_json:
        emit_json({"artifact": result.artifact.id, "path": str(result.artifact.path)})
    else:
        emit_artifact(result.artifact, result.created, as_json=False)


@click.group("kb")
def kb_group() -> None:
    """Search and evaluate the regulatory knowledge base (build it with `hcrmp-data build-kb`)."""


@kb_group.command("search")
@click.argument("query")
@click.option("-k", "k", type=click.IntRange(min=1), default=3, show_default=True, help="Passages to return.")
@click.option("--index", "index_ref", default=None, help="KB artifact id, id prefix or path [latest built].")
@click.option("--embedder", type=EMBEDDER_CHOICE, default=None, help="Fail unless the KB used this embedder.")
@_embedder_flags
@json_option
@click.pass_obj
def kb_search(
    obj: Context,
    query: str,
    k: int,
    index_ref: str | None,
    embedder: str | None,
    hash_dim: int | None,
    openai_base_url: str | None,
    openai_model: str | None,
    as_json: bool,
) -> None:
    """Print the top-k passages for QUERY, a driving condition in words or as key=value pairs.

    \b
      hcrmp-data kb search "merging from a short ramp into dense traffic" -k 3
    """
    from hcrmp_data.kb.retrieval import KnowledgeBase

    options = _query_options(hash_dim, openai_base_url, openai_model)
    kb = KnowledgeBase.open(index_ref, obj.home, embedder=embedder, options=options)
    result = kb.search(query, k=k)
    if as_json:
        emit_json([hit.to_dict() for hit in result.hits])
        return
    click.echo(f"{kb.id} ({kb.embedder.name}), top {len(result.hits)} for: {query}")
    for hit in result.hits:
        p = hit.passage
        click.echo(f"{hit.rank}. {p.id}  score {hit.score:.3f}  [{p.source}, {p.provision}]")
        click.echo(f"   {p.text}")
        click.echo(f"   tags: {', '.join(p.tags)}; prior: {p.prior.to_json()}")


def _query_options(hash_dim: int | None, base_url: str | None, model: str | None) -> Any:
    """Embedder options for query time, or None to take them from the artifact's manifest."""
    if hash_dim is None and base_url is None and model is None:
        return None
    from hcrmp_data.kb.embedders import EmbedderOptions

    defaults = EmbedderOptions()
    return EmbedderOptions(
        hash_dim=hash_dim if hash_dim is not None else defaults.hash_dim,
        openai_base_url=base_url or defaults.openai_base_url,
        openai_model=model or defaults.openai_model,
    )


@kb_group.command("eval")
@click.option(
    "--embedder",
    "embedders",
    type=EMBEDDER_CHOICE,
    multiple=True,
    help="Embedder(s) to evaluate (repeatable) [minilm and hash; hybrid and openai only when named].",
)
@click.option("--corpus", default="kb", show_default=True, help="Corpus folder or JSONL file.")
@click.option("--queries", default=None, help="Labelled eval set (JSONL) [CORPUS/eval/queries.jsonl].")
@click.option("-k", "k", type=click.IntRange(min=1), default=3, show_default=True, help="Cut-off rank.")
@click.option("--misses", "show_misses", is_flag=True, help="Also list the queries with no hit (text output).")
@_embedder_flags
@json_option
@click.pass_obj
def kb_eval(
    obj: Context,
    embedders: tuple[str, ...],
    corpus: str,
    queries: str | None,
    k: int,
    show_misses: bool,
    hash_dim: int | None,
    openai_base_url: str | None,
    openai_model: str | None,
    as_json: bool,
) -> None:
    """Retrieval quality on the labelled conditions: hit@k, recall@k and MRR per embedder.

    Builds each index in memory from the corpus (nothing is written to the store).

    \b
      hcrmp-data kb eval --json
    """
    from pathlib import Path

    from hcrmp_data.kb.corpus import corpus_files, load_corpus
    from hcrmp_data.kb.embedders import make_embedder
    from hcrmp_data.kb.evaluate import DEFAULT_QUERIES, evaluate, load_queries
    from hcrmp_data.kb.retrieval import KnowledgeBase

    loaded = load_corpus(corpus)
    root, _ = corpus_files(corpus)
    query_path = Path(queries) if queries else root / DEFAULT_QUERIES
    labelled = load_queries(query_path, loaded)
    options = _query_options(hash_dim, openai_base_url, openai_model)
    reports = []
    for name in embedders or ("minilm", "hash"):
        kb = KnowledgeBase.from_corpus(loaded, make_embedder(name, options))
        reports.append(evaluate(kb, labelled, k=k))
    if as_json:
        emit_json(
            {
                "corpus": str(corpus),
                "corpus_sha256": loaded.sha256,
                "passages": len(loaded),
                "queries_file": str(query_path),
                "queries": len(labelled),
                "k": k,
                "results": [r.to_dict() for r in reports],
            }
        )
        return
    click.echo(f"{len(labelled)} queries over {len(loaded)} passages ({query_path}), k={k}")
    click.echo(f"{'embedder':<8}  {'hit@' + str(k):>6}  {'recall@' + str(k):>8}  {'mrr':>6}  dev / test hit@{k}")
    for report in reports:
        m = report.metrics()
        dev, test = report.metrics(split="dev"), report.metrics(split="test")
        click.echo(
            f"{report.embedder:<8}  {m[f'hit@{k}']:>6.3f}  {m[f'recall@{k}']:>8.3f}  {m['mrr']:>6.3f}  "
            f"{dev[f'hit@{k}']:.3f} / {test[f'hit@{k}']:.3f}"
        )
        if show_misses:
            for miss in report.misses():
                click.echo(f"    miss {miss['query']}: top {', '.join(miss['top'])}")
