"""YAML config files into validated, typed models, with errors naming file, key and need.

Parsing is bounded, so a hostile or broken file costs milliseconds and a short message:

* at most :data:`MAX_FILE_BYTES` are read; a longer file is refused unparsed;
* the text must be UTF-8 (a bad byte is reported with its offset);
* nesting is at most :data:`MAX_DEPTH` levels, counted while composing (before any
  recursion can overflow) and again through aliases;
* anchors and aliases are allowed, but the document as if every alias were copied out
  (what a validator walks) may hold at most :data:`MAX_NODES` nodes, and an alias may
  not refer to the node that contains it: a "billion laughs" file is refused after
  composing, before anything is built from it;
* a key given twice in one mapping is refused (YAML would silently keep the last).

Messages stay short: an offending value is shown cut to :data:`SHOWN_CHARS` characters
(never a whole mapping), and at most :data:`MAX_PROBLEMS` problems are listed.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import yaml
from pydantic import BaseModel, Field, ValidationError

M = TypeVar("M", bound=BaseModel)

MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 64
MAX_NODES = 100_000
SHOWN_CHARS = 80
MAX_PROBLEMS = 20

# A horizontal coordinate in a swarm frame (north or east of the origin), metres: beyond
# 1000 km a flat local frame means nothing, and products of such numbers stay finite.
FrameCoord = Annotated[float, Field(ge=-1e6, le=1e6)]
FramePoint = tuple[FrameCoord, FrameCoord]


def cli_number(
    low: float | None = None,
    high: float | None = None,
    *,
    integer: bool = False,
    above: bool = False,
) -> Callable[[str], float]:
    """An argparse ``type``: a finite number in ``low..high`` (``above``: strictly over ``low``).

    A bad value is argparse's own one-line error and exit status 2.
    """

    def parse(text: str) -> float:
        try:
            value: float = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{'a whole number' if integer else 'a number'} (got {shorten(repr(text))})"
            ) from None
        bad = not math.isfinite(value) or (high is not None and value > high)
        if low is not None:
            bad = bad or value < low or (above and value == low)
        if bad:
            lo = "" if low is None else f"{'>' if above else '≥'} {low:g}"
            hi = "" if high is None else f"≤ {high:g}"
            within = " and ".join(x for x in (lo, hi) if x) or "finite"
            raise argparse.ArgumentTypeError(f"a number {within} (got {shorten(text)})")
        return value

    return parse


def shorten(text: str, limit: int = SHOWN_CHARS) -> str:
    """``text`` cut to ``limit`` characters, marking the cut."""
    return text if len(text) <= limit else text[: limit - 1] + "…"


class ConfigError(ValueError):
    """A config file that cannot be used: says which file, which key and what was expected.

    One problem gives a one-line message; several give one line each.
    """

    def __init__(self, source: str, problems: list[tuple[str, str]]) -> None:
        self.source = source
        self.problems = problems
        lines = [f"{source}: {key}: {need}" for key, need in problems[:MAX_PROBLEMS]]
        if len(problems) > MAX_PROBLEMS:
            lines.append(f"{source}: … and {len(problems) - MAX_PROBLEMS} more problems")
        if len(lines) == 1:
            super().__init__(f"invalid config: {lines[0]}")
        else:
            super().__init__("invalid config\n  " + "\n  ".join(lines))


def _key_path(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in {"function-after", "function-before", "function-wrap"}:
            continue
        else:
            out += ("." if out else "") + shorten(str(part), 40)
    return shorten(out, 2 * SHOWN_CHARS) or "(top level)"


def _problems(err: ValidationError) -> list[tuple[str, str]]:
    problems = []
    for e in err.errors():
        # Tagged unions add the tag name to the location; drop it for the reader.
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("tagged")))
        need = e["msg"]
        value = e.get("input")
        if e["type"] == "extra_forbidden":
            need = "unknown key (check the spelling)"
        elif e["type"] == "value_error":  # a validator's own words, without pydantic's prefix
            need = need.removeprefix("Value error, ")
        elif e["type"] == "finite_number":
            need = f"a finite number (got {shorten(repr(value))})"
        elif "input" in e and e["type"] != "missing" and not isinstance(value, dict | list):
            need = f"{need} (got {shorten(repr(value))})"
        problems.append((_key_path(loc), shorten(need, 3 * SHOWN_CHARS)))
    return problems


def model_from_mapping(data: Any, model: type[M], source: str) -> M:
    """Validate an already-parsed mapping; ``source`` names it in errors."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        got = type(data).__name__
        raise ConfigError(source, [("(top level)", f"a mapping of keys to values (got a {got})")])
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise ConfigError(source, _problems(err)) from None
    except RecursionError:  # only reachable from code; files are bounded in depth
        raise ConfigError(source, [("(top level)", "a mapping nested less deeply")]) from None


class _LimitError(Exception):
    """A bound of the parser was exceeded at ``mark``."""

    def __init__(self, mark: Any, need: str) -> None:
        super().__init__(need)
        self.mark = mark
        self.need = need


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing deep nesting while it composes."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _LimitError(self.peek_event().start_mark, f"at most {MAX_DEPTH} levels deep")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_keys(node: yaml.MappingNode) -> None:
    seen: set[tuple[str, str]] = set()
    for key, _ in node.value:
        if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
            if (key.tag, key.value) in seen:
                raise _LimitError(key.start_mark, f"each key once ({shorten(key.value)!r} repeats)")
            seen.add((key.tag, key.value))


def _check_graph(root: yaml.Node) -> None:
    """Refuse cyclic aliases, and documents too large or too deep once aliases expand."""
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    open_nodes: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, finished = stack.pop()
        k = id(node)
        kids = _children(node)
        if finished:
            open_nodes.discard(k)
            size[k] = 1 + sum(size[id(c)] for c in kids)
            depth[k] = 1 + max((depth[id(c)] for c in kids), default=0)
            if size[k] > MAX_NODES:
                need = f"at most {MAX_NODES} values with aliases expanded"
                raise _LimitError(node.start_mark, need)
            if depth[k] > MAX_DEPTH:
                raise _LimitError(node.start_mark, f"at most {MAX_DEPTH} levels deep with aliases")
            continue
        if k in size:
            continue
        if k in open_nodes:
            raise _LimitError(node.start_mark, "no alias inside its own anchor")
        if isinstance(node, yaml.MappingNode):
            _check_keys(node)
        open_nodes.add(k)
        stack.append((node, True))
        stack.extend((c, False) for c in kids if id(c) not in size)


def _parse_yaml(text: str) -> Any:
    """The one document in ``text`` (None if empty), within the bounds above.

    Raises :class:`_LimitError` for an exceeded bound, :class:`yaml.YAMLError` for bad YAML.
    """
    loader = _BoundedLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_graph(node)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def _where(mark: Any) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(file)"


def _read_text(p: Path) -> str:
    try:
        with p.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(str(p), [("(file)", f"a readable file ({exc.strerror})")]) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(str(p), [("(file)", f"a file of at most {MAX_FILE_BYTES} bytes")])
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        where = f"byte {exc.start} (line {line})"
        raise ConfigError(
            str(p), [(where, f"UTF-8 text (got byte 0x{raw[exc.start]:02x})")]
        ) from None


def load_yaml(path: str | Path) -> Any:
    """Parse the YAML file ``path`` within the bounds above; any failure is a ConfigError."""
    p = Path(path)
    text = _read_text(p)
    try:
        return _parse_yaml(text)
    except _LimitError as exc:
        raise ConfigError(str(p), [(_where(exc.mark), exc.need)]) from None
    except yaml.reader.ReaderError as exc:
        line = text[: exc.position].count("\n") + 1
        need = f"valid YAML (unacceptable character #x{exc.character:04x})"
        raise ConfigError(str(p), [(f"line {line}", need)]) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "unreadable"
        raise ConfigError(str(p), [(_where(mark), f"valid YAML ({shorten(problem)})")]) from None
    except yaml.YAMLError as exc:
        raise ConfigError(str(p), [("(file)", f"valid YAML ({shorten(str(exc))})")]) from None
    except (ValueError, TypeError, OverflowError) as exc:  # e.g. an integer of 10,000 digits
        raise ConfigError(str(p), [("(file)", f"valid values ({shorten(str(exc))})")]) from None


def load_model(path: str | Path, model: type[M], section: str | None = None) -> M:
    """Parse YAML ``path`` (optionally one top-level ``section`` of it) into ``model``."""
    p = Path(path)
    data = load_yaml(p)
    if data is None:
        raise ConfigError(
            str(p), [("(top level)", "a mapping of keys to values (the file is empty)")]
        )
    if section is not None:
        if not isinstance(data, dict) or section not in data:
            raise ConfigError(str(p), [(section, "a section with this name")])
        data = data[section]
        try:
            return model_from_mapping(data, model, str(p))
        except ConfigError as err:
            raise ConfigError(str(p), [(f"{section}.{k}", n) for k, n in err.problems]) from None
    return model_from_mapping(data, model, str(p))
