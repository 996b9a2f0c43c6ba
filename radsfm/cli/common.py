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
