"""Shared CLI plumbing: the context object, the one ``--json`` convention, and stage config options."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import click

from hcrmp_data.config import apply_overrides, deep_merge, finite_json, from_dict, load_toml, set_dotted

T = TypeVar("T")
F = TypeVar("F", bound=Callable[..., Any])


@dataclass
class Context:
    """What every command gets from the group: the resolved output root."""

    home: Path


def emit_json(document: Any) -> None:
    """Print one JSON document on stdout (NaN/inf become null so the output stays valid JSON)."""
    click.echo(json.dumps(finite_json(document), indent=2, sort_keys=False))


json_option = click.option("--json", "as_json", is_flag=True, help="Print one JSON document on stdout.")


# -- stage configs: --config FILE, --set KEY=VALUE, --print-config ------------------------------------


def resolve_config(
    cls: type[T],
    config_file: str | os.PathLike[str] | None = None,
    overrides: Iterable[str] = (),
    *,
    section: str | None = None,
    base: Mapping[str, Any] | None = None,
) -> T:
    """The dataclass config from defaults, then ``base``, then a TOML file, then ``--set`` overrides.

    With ``section``, a file that has a ``[section]`` table contributes only that table, so one
    pipeline file can hold every stage's config. Unknown keys and wrong types raise ConfigError
    naming the file or flag and the key.
    """
    data: dict[str, Any] = dict(base or {})
    sources = []
    if config_file is not None:
        loaded = load_toml(config_file)
        if section is not None and isinstance(loaded.get(section), dict):
            loaded = loaded[section]
            sources.append(f"{config_file} [{section}]")
        else:
            sources.append(str(config_file))
        data = deep_merge(data, loaded)
    overrides = list(overrides)
    if overrides:
        data = apply_overrides(data, overrides)
        sources.append("--set")
    return from_dict(cls, data, where=" + ".join(sources) or "config")


def config_options(cls: type[Any], *, section: str | None = None,
                   flags: Mapping[str, str] | None = None) -> Callable[[F], F]:
    """Decorator giving a command ``--config FILE``, repeatable ``--set KEY=VALUE`` and ``--print-config``.

    The command receives ``config`` (an instance of ``cls``) instead of the three options.
    ``flags`` maps the command's own options to config keys (``{"envs": "ppo.n_envs"}``): a given flag
    (not None) overrides the file and ``--set``, and the command no longer receives it, so the config
    it runs is the one ``--print-config`` prints (TOML, or JSON when the command's ``--json`` is on)
    before it exits without running the command.

    Example:
        @group.command("build-kb")
        @config_options(KbConfig, section="kb")
        @json_option
        @click.pass_obj
        def build_kb(obj: Context, config: KbConfig, as_json: bool) -> None: ...
    """

    def decorator(fn: F) -> F:
        @click.option(
            "--config",
            "config_file",
            type=click.Path(dir_okay=False),
            default=None,
            help="TOML file with config values (unknown keys are errors).",
        )
        @click.option(
            "--set",
            "overrides",
            multiple=True,
            metavar="KEY=VALUE",
            help="Override one config value, e.g. --set seed=3 or --set ppo.lr=3e-4 (repeatable).",
        )
        @click.option("--print-config", is_flag=True, help="Print the resolved config and exit.")
        @functools.wraps(fn)
        def wrapper(
            *args: Any, config_file: str | None, overrides: tuple[str, ...], print_config: bool, **kwargs: Any
        ) -> Any:
            config = resolve_config(cls, config_file, overrides, section=section)
            given = {key: kwargs.pop(name) for name, key in (flags or {}).items()}
            config = apply_flags(config, {key: value for key, value in given.items() if value is not None})
            if print_config:
                data = dataclasses.asdict(config)
                if kwargs.get("as_json"):
                    emit_json(data)
                else:
                    click.echo(dumps_toml(data), nl=False)
                return None
            return fn(*args, config=config, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorator


def apply_flags(config: T, values: Mapping[str, Any]) -> T:
    """``config`` with dotted keys set (``{"ppo.n_envs": 8}``), validated like ``--set``."""
    if not values:
        return config
    data = dataclasses.asdict(config)  # type: ignore[call-overload]
    for key, value in values.items():
        set_dotted(data, key, value, where="command options")
    return from_dict(type(config), data, where="command options")


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def dumps_toml(data: Mapping[str, Any]) -> str:
    """TOML text for a config dict, readable back by ``--config`` (None values become comments)."""
    lines: list[str] = []
    _toml_table(data, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _toml_table(data: Mapping[str, Any], prefix: list[str], lines: list[str]) -> None:
    if prefix:
        lines.append("")
        lines.append("[" + ".".join(_toml_key(p) for p in prefix) + "]")
    tables = []
    for key, value in data.items():
        if isinstance(value, Mapping):
            tables.append((key, value))
        elif value is None:
            lines.append(f"# {_toml_key(key)} is unset (None)")
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in tables:
        _toml_table(value, [*prefix, str(key)], lines)


def _toml_key(key: Any) -> str:
    key = str(key)
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Mapping):
        items = ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items() if v is not None)
        return "{" + items + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(str(value))


# -- artifact-writing commands: one output convention -------------------------------------------------


def emit_artifact(artifact: Any, created: bool, as_json: bool, **extra: Any) -> None:
    """Report a built (or already existing) artifact: ``{"artifact", "path", "created", ...}`` with --json.

    An existing id is a no-op, and the text output says so, so a rerun never looks like new work.
    """
    if as_json:
        emit_json({"artifact": artifact.id, "path": str(artifact.path), "created": created, **extra})
    elif created:
        click.echo(f"built {artifact.id} at {artifact.path}")
    else:
        click.echo(f"{artifact.id} already exists at {artifact.path}: nothing to do (same inputs, same id)")
