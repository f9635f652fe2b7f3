"""Finding block types: the library (``domain.Name``), files (``./x.py:Name``), modules and entry points."""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import pkgutil
import sys
from functools import lru_cache
from pathlib import Path

from flowears.block import Block

ENTRY_POINT_GROUP = "flowears.blocks"


class UnknownBlockType(LookupError):
    """A type name that names no block; ``hint`` carries a close match."""

    def __init__(self, message: str, hint: str = "") -> None:
        super().__init__(message)
        self.hint = hint


def _is_block_class(obj: object) -> bool:
    from flowears.block import Source

    return isinstance(obj, type) and issubclass(obj, Block) and obj not in (Block, Source)


def _tag(cls: type[Block], name: str) -> type[Block]:
    # The user-facing name is the one a graph file writes; keep the first name it was found under.
    if not cls.__dict__.get("_registered_name"):
        cls.type_name = name
        cls._registered_name = name
    return cls


@lru_cache(maxsize=1)
def library_blocks() -> dict[str, type[Block]]:
    """Every block of ``flowears.blocks`` (``{"dsp.Stft": Stft, ...}``) and of installed entry points."""
    from importlib import metadata  # 20 ms: only when every block is listed

    import flowears.blocks as lib

    found: dict[str, type[Block]] = {}
    for info in sorted(pkgutil.iter_modules(lib.__path__), key=lambda i: i.name):
        if not info.ispkg:
            continue
        try:
            module = importlib.import_module(f"flowears.blocks.{info.name}")
        except Exception as exc:  # one broken domain must not hide the others
            print(f"flowears: warning: block domain {info.name!r} failed to import: {type(exc).__name__}: {exc}",
                  file=sys.stderr)
            continue
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr, None)
            if _is_block_class(obj):
                found[f"{info.name}.{attr}"] = _tag(obj, f"{info.name}.{attr}")
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            obj = ep.load()
        except Exception as exc:  # a broken plug-in must not break the library
            print(f"flowears: warning: entry point {ep.name!r} ({ep.value}) failed to load: {exc}",
                  file=sys.stderr)
            continue
        if _is_block_class(obj):
            found.setdefault(ep.name, _tag(obj, ep.name))
    return found


def _library_block(type_name: str) -> type[Block] | None:
    """The library block ``domain.Name`` alone, importing only its domain package and its own module.

    The domain packages import their blocks' modules on first use (:func:`flowears.lazy.lazy_attributes`),
    so a graph loads the modules it names and no others; ``None`` when the library has no such block (an
    entry point, or a misspelling: :func:`library_blocks` then loads everything).
    """
    domain, _, attr = type_name.partition(".")
    if not domain.isidentifier() or not attr.isidentifier() or domain.startswith("_"):
        return None
    if importlib.util.find_spec(f"flowears.blocks.{domain}") is None:
        return None
    try:
        module = importlib.import_module(f"flowears.blocks.{domain}")
    except Exception:  # reported by library_blocks, with the others
        return None
    if attr not in getattr(module, "__all__", ()):
        return None
    obj = getattr(module, attr, None)
    return _tag(obj, type_name) if _is_block_class(obj) else None


def library_name(cls: type) -> str | None:
    """The graph-file name (``domain.Name``) of a block class of the library, ``None`` for any other class.

    A class imported directly (``flowears.blocks.io.device:DeviceSource``) has no ``type_name`` until the
    registry has resolved it; messages should still name it as a graph file does.
    """
    parts = getattr(cls, "__module__", "").split(".")
    if len(parts) < 3 or parts[:2] != ["flowears", "blocks"]:
        return None
    name = f"{parts[2]}.{cls.__name__}"
    return name if _library_block(name) is cls else None


def _load_file(path: Path) -> object:
    key = "flowears_user_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, path)
    if spec is None or spec.loader is None:
        raise UnknownBlockType(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[key]
        raise UnknownBlockType(f"importing {path} failed: {type(exc).__name__}: {exc}") from None
    return module


def resolve(type_name: str, base_dir: Path) -> type[Block]:
    """The block class a graph file's ``type:`` names.

    Parameters
    ----------
    type_name : str
        ``dsp.Stft`` (library or entry point), ``./my_blocks.py:Gate`` (a file, relative
        to the graph file's folder), or ``package.module:Gate``.
    base_dir : pathlib.Path
        Folder of the graph file that names it.

    Raises
    ------
    UnknownBlockType
        With a close-match hint.
    """
    if ":" in type_name:
        where, _, attr = type_name.rpartition(":")
        if where.endswith(".py") or "/" in where:
            path = (base_dir / where).resolve() if not Path(where).is_absolute() else Path(where)
            if not path.is_file():
                raise UnknownBlockType(f"block file {where!r} not found",
                                       f"looked for {path}: paths in type: are relative to the graph file's folder")
            module = _load_file(path)
        else:
            try:
                module = importlib.import_module(where)
            except ImportError as exc:
                raise UnknownBlockType(f"cannot import module {where!r}: {exc}") from None
            except Exception as exc:
                raise UnknownBlockType(f"importing {where!r} failed: {type(exc).__name__}: {exc}") from None
        obj = getattr(module, attr, None)
        if obj is None:
            from flowears.diagnostics import did_you_mean

            names = [n for n, v in vars(module).items() if _is_block_class(v)]
            raise UnknownBlockType(f"{where!r} has no block {attr!r}", did_you_mean(attr, names)
                                   or (f"blocks there: {', '.join(names)}" if names else ""))
        if not _is_block_class(obj):
            raise UnknownBlockType(f"{type_name!r} is not a Block subclass")
        return _tag(obj, type_name)
    found = _library_block(type_name)
    if found is not None:
        return found
    blocks = library_blocks()
    if type_name in blocks:
        return blocks[type_name]
    from flowears.diagnostics import did_you_mean

    hint = did_you_mean(type_name, blocks)
    if not hint:
        # a bare class name: find it in any domain
        same = [n for n in blocks if n.split(".")[-1].lower() == type_name.split(".")[-1].lower()]
        hint = f"did you mean {' or '.join(map(repr, same))}?" if same else "`flowears blocks` lists them all"
    raise UnknownBlockType(f"unknown block type {type_name!r}", hint)
