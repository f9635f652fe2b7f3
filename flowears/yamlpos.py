"""YAML loading that remembers where every key and value came from."""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Any

import yaml

from flowears.diagnostics import Diagnostic, GraphError, Pos


class YMap(dict):
    """A mapping from a YAML file, with the position of itself, of each key and of each value."""

    pos: Pos
    key_pos: dict
    val_pos: dict


class YList(list):
    """A sequence from a YAML file, with the position of itself and of each item."""

    pos: Pos
    item_pos: list


def _pos(file: str, node: yaml.Node) -> Pos:
    return Pos(file, node.start_mark.line + 1, node.start_mark.column + 1)


class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading YAML 1.2 floats such as ``1e6``, ``1E-3``, ``-2e+1`` as numbers.

    PyYAML follows YAML 1.1, where a float needs a dot and a signed exponent (``1.0e+6``); ``1e6`` would
    be the string ``'1e6'``, and a parameter or a coordinate written so would fail far from the file.
    The resolver is added on this subclass only, never on :class:`yaml.SafeLoader` itself.
    """


Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


class _Loader(Yaml12Loader):
    pass


class NotUtf8(ValueError):
    """Bytes that are not UTF-8 text; the message says where (``line``, ``col``: 1-based, in characters)."""

    def __init__(self, byte: int, line: int, col: int, utf16: bool = False) -> None:
        self.byte, self.line, self.col = byte, line, col
        what = "UTF-16 text, not UTF-8" if utf16 else f"not UTF-8 text (byte 0x{byte:02X} at line {line}, column {col})"
        super().__init__(what)


def decode_utf8(data: bytes) -> str:
    """Decode a text file's bytes as UTF-8 (a leading byte-order mark is dropped).

    Raises
    ------
    NotUtf8
        With the first bad byte and its line and column, so the message can point at it.
    """
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise NotUtf8(data[0], 1, 1, utf16=True)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        before = data[:exc.start]
        line = before.count(b"\n") + 1
        start = before.rfind(b"\n") + 1
        col = len(before[start:].decode("utf-8-sig", errors="replace")) + 1
        raise NotUtf8(data[exc.start], line, col) from None


AUDIO_MAGIC = {b"RIFF": "WAV", b"RF64": "WAV", b"fLaC": "FLAC", b"OggS": "OGG", b"FORM": "AIFF"}


class TextFileError(ValueError):
    """A text file (graph, array) that cannot be read as text.

    ``str()`` names the path, except when ``line`` and ``col`` (1-based; 0 when there is no place in
    the file) point at the problem: then the caller shows ``FILE:LINE:COL``. ``hint`` says what would fix it.
    """

    def __init__(self, message: str, hint: str = "", line: int = 0, col: int = 0) -> None:
        super().__init__(message)
        self.hint, self.line, self.col = hint, line, col


def display_path(path: str | Path) -> str:
    """A path as messages show it: relative to the working folder when it is inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except (ValueError, OSError):
        return str(path)


def read_text(path: Path, kind: str, suffixes: tuple[str, ...] = (".yaml", ".yml"), audio_hint: str = "") -> str:
    """Read a YAML text file as UTF-8, with messages that say what the path really is.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    kind : str
        What it should be (``"graph file"``, ``"array file"``), for the messages.
    suffixes : tuple of str
        Names of such files, for the suggestions when ``path`` is a folder or missing.
    audio_hint : str
        What to say when ``path`` is an audio file (default: give it as a graph's input).

    Raises
    ------
    TextFileError
        ``path`` is missing, a folder, an audio file, unreadable, or not UTF-8.
    """
    article = "an" if kind[:1] in "aeiou" else "a"

    def listing(folder: Path) -> list[str]:
        try:
            return sorted(p.name for p in folder.iterdir() if p.suffix.lower() in suffixes and p.is_file())
        except OSError:
            return []

    if path.is_dir():
        found = listing(path)
        hint = (f"it holds {', '.join(found[:5])}{' ...' if len(found) > 5 else ''}: give one of them, e.g. "
                f"{path / found[0]}" if found else f"it holds no {' or '.join(suffixes)} file")
        raise TextFileError(f"{path} is a folder, not {article} {kind}", hint)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        names = {Path(n).stem: n for n in listing(path.parent)}  # stems: a shared ".yaml" is no likeness
        close = difflib.get_close_matches(path.stem, list(names), n=3, cutoff=0.6)
        hint = ("did you mean " + " or ".join(repr(str(path.parent / names[c])) for c in close) + "?"
                if close else "")
        raise TextFileError(f"cannot read {kind} {path}: No such file or directory", hint) from None
    except OSError as exc:
        raise TextFileError(f"cannot read {kind} {path}: {exc.strerror}") from None
    audio = AUDIO_MAGIC.get(data[:4])
    if audio is not None:
        raise TextFileError(f"{path} is an audio file ({audio}), not {article} {kind}", audio_hint or
                            f"an audio file is the input of a graph: flowears run GRAPH -a input={path}")
    try:
        return decode_utf8(data)
    except NotUtf8 as exc:
        raise TextFileError(str(exc), "save the file as UTF-8", exc.line, exc.col) from None


def safe_load(text: str) -> Any:
    """``yaml.safe_load`` with YAML 1.2 floats (see :class:`Yaml12Loader`), without positions."""
    return yaml.load(text, Loader=Yaml12Loader)  # noqa: S506 - a SafeLoader subclass


def _convert(node: yaml.Node, file: str, loader: _Loader) -> Any:
    if isinstance(node, yaml.MappingNode):
        out = YMap()
        out.pos, out.key_pos, out.val_pos = _pos(file, node), {}, {}
        loader.flatten_mapping(node)
        for key_node, value_node in node.value:
            key = _convert(key_node, file, loader)
            if isinstance(key, dict | list):
                raise GraphError([Diagnostic("a mapping key must be a plain value", _pos(file, key_node))])
            if key in out:
                raise GraphError([Diagnostic(f"duplicate key {key!r}", _pos(file, key_node),
                                             f"it is first set at {out.key_pos[key]}")])
            out[key] = _convert(value_node, file, loader)
            out.key_pos[key] = _pos(file, key_node)
            out.val_pos[key] = _pos(file, value_node)
        return out
    if isinstance(node, yaml.SequenceNode):
        seq = YList()
        seq.pos, seq.item_pos = _pos(file, node), []
        for item in node.value:
            seq.append(_convert(item, file, loader))
            seq.item_pos.append(_pos(file, item))
        return seq
    return loader.construct_object(node, deep=True)


def _reader_error(exc: yaml.reader.ReaderError, text: str, file: str) -> Diagnostic:
    """A control character YAML refuses, at its line and column."""
    before = text[:exc.position]
    line, col = before.count("\n") + 1, exc.position - (before.rfind("\n") + 1) + 1
    return Diagnostic(f"control character 0x{exc.character:02X} is not allowed in YAML text", Pos(file, line, col),
                      "is this a binary file? a graph file is text; remove the character")


def load_yaml(text: str, file: str) -> Any:
    """Parse YAML text into plain values where mappings are :class:`YMap` and lists :class:`YList`.

    Raises
    ------
    GraphError
        With the file, line and column of a syntax error.
    """
    try:
        loader = _Loader(text)  # checks the characters first
    except yaml.reader.ReaderError as exc:
        raise GraphError([_reader_error(exc, text, file)]) from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        return _convert(node, file, loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        pos = Pos(file, mark.line + 1, mark.column + 1) if mark else None
        problem = exc.problem or exc.context or "syntax error"
        raise GraphError([Diagnostic(f"YAML syntax: {problem}", pos,
                                     "check indentation, colons and quotes around the line")]) from None
    except yaml.YAMLError as exc:
        raise GraphError([Diagnostic(f"YAML: {exc}", Pos(file, 1, 1))]) from None
    finally:
        loader.dispose()


def parse_scalar(text: str) -> Any:
    """Read a command-line value as a graph file would (``4`` is an int, ``1e6`` a float, ``a.wav`` a string)."""
    try:
        value = safe_load(text)
    except yaml.YAMLError:
        return text
    return text if value is None and text.strip() not in ("null", "~", "") else value


def pos_of(container: Any, key: Any, default: Pos | None = None) -> Pos | None:
    """Position of ``container[key]`` (value) when known."""
    if isinstance(container, YMap):
        return container.val_pos.get(key, getattr(container, "pos", default))
    if isinstance(container, YList) and isinstance(key, int) and key < len(container.item_pos):
        return container.item_pos[key]
    return getattr(container, "pos", default)


def key_pos_of(container: Any, key: Any, default: Pos | None = None) -> Pos | None:
    """Position of the key ``key`` in a mapping when known."""
    if isinstance(container, YMap):
        return container.key_pos.get(key, getattr(container, "pos", default))
    return getattr(container, "pos", default)
