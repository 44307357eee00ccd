"""YAML config files into validated, typed models, with errors naming file, key and need."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A config file that cannot be used: says which file, which key and what was expected."""

    def __init__(self, source: str, problems: list[tuple[str, str]]) -> None:
        self.source = source
        self.problems = problems
        lines = [f"{source}: {key}: {need}" for key, need in problems]
        super().__init__("invalid config\n  " + "\n  ".join(lines))


def _key_path(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in {"function-after", "function-before", "function-wrap"}:
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _problems(err: ValidationError) -> list[tuple[str, str]]:
    problems = []
    for e in err.errors():
        # Tagged unions add the tag name to the location; drop it for the reader.
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("tagged")))
        need = e["msg"]
        if e["type"] == "extra_forbidden":
            need = "unknown key (check the spelling)"
        elif "input" in e and e["type"] != "missing":
            need = f"{need} (got {e['input']!r})"
        problems.append((_key_path(loc), need))
    return problems


def model_from_mapping(data: Any, model: type[M], source: str) -> M:
    """Validate an already-parsed mapping; ``source`` names it in errors."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(source, [("(top level)", "a mapping of keys to values")])
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise ConfigError(source, _problems(err)) from None


def load_model(path: str | Path, model: type[M], section: str | None = None) -> M:
    """Parse YAML ``path`` (optionally one top-level ``section`` of it) into ``model``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(p), [("(file)", f"a readable file ({exc.strerror})")]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(file)"
        raise ConfigError(
            str(p), [(where, f"valid YAML ({getattr(exc, 'problem', exc)})")]
        ) from None
    if section is not None:
        if not isinstance(data, dict) or section not in data:
            raise ConfigError(str(p), [(section, "a section with this name")])
        data = data[section]
        try:
            return model_from_mapping(data, model, str(p))
        except ConfigError as err:
            raise ConfigError(str(p), [(f"{section}.{k}", n) for k, n in err.problems]) from None
    return model_from_mapping(data, model, str(p))
