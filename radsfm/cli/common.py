"""Options and rendering shared by the subcommands."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import click

from radsfm.config import ConfigError


def config_options(f: Callable[..., Any]) -> Callable[..., Any]:
    f = click.option(
        "--set",
        "set_",
        multiple=True,
        metavar="KEY=VALUE",
        help="Override one config option (repeatable), e.g. --set itd.max_iterations=20",
    )(f)
    f = click.option(
        "--config",
        "config_file",
        type=click.Path(dir_okay=False),
        help="YAML config file (layout of configs/default.yaml; only what you change).",
    )(f)
    return f


ENGINE_WORKERS_HELP = (
    "Worker processes (local: N > 1 leaves this process; LocalCluster: 0 = one per core) "
    "[default: 0]."
)

ADDRESS_HELP = "Dask scheduler (implies --engine dask) [default: start a LocalCluster]."


def engine_options(
    engine_help: str, workers_help: str = ENGINE_WORKERS_HELP
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """--engine / --address / --workers (in that order), with the command's own help texts for
    --engine and --workers; turn the values into --set entries with ``engine_overrides`` and
    ``flag_overrides(workers=...)``."""

    def decorator(f: Callable[..., Any]) -> Callable[..., Any]:
        f = click.option("--workers", type=int, default=None, metavar="N", help=workers_help)(f)
        f = click.option("--address", default=None, metavar="tcp://HOST:PORT", help=ADDRESS_HELP)(f)
        f = click.option(
            "--engine", type=click.Choice(["local", "dask"]), default=None, help=engine_help
        )(f)
        return f

    return decorator


def engine_overrides(engine: str | None, address: str | None) -> list[str]:
    """--engine / --address as --set entries (shared by batch, retriangulate and localize); an
    address alone means engine dask."""
    if engine is None and address:
        engine = "dask"
    out = []
    if engine is not None:
        out.append(f"engine='{engine}'")
    if address is not None:
        out.append(f"address='{address}'")
    return out


def user_errors(f: Callable[..., Any]) -> Callable[..., Any]:
    """Turns the library's input errors into click errors (one line, exit code 1)."""

    @functools.wraps(f)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from radsfm.io.colmap import ModelError

        try:
            return f(*args, **kwargs)
        except (ModelError, ConfigError) as e:
            raise click.ClickException(str(e)) from None
        except OSError as e:
            raise click.ClickException(f"{e.strerror or e}: {e.filename or ''}".strip()) from None

    return wrapper


def flag_overrides(**flags: Any) -> list[str]:
    """Explicit command-line flags as --set entries (they win over --config and --set)."""
    out = []
    for key, value in flags.items():
        if value is None:
            continue
        if isinstance(value, bool):
            value = "true" if value else "false"
        out.append(f"{key}={value}")
    return out
