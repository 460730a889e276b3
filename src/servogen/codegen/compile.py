"""Compiling a ``casadi.Function`` to C and loading it back: ``compile_function``.

Used for the law of :mod:`servogen.control.law`, the plant step and the fused loop. The
C source is generated in a private folder (concurrent processes never compile each
other's source), compiled by :func:`servogen.codegen.c_code.compile_shared` (cached by the
source's hash), and loaded with ``casadi.external``. Every failure is a
:class:`~servogen.errors.CompilerError`. Knows nothing of what the function computes.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, overload

import casadi as ca

from servogen.codegen.c_code import compile_shared, find_compiler, polish, zeros_size
from servogen.codegen.c_math import libm_flags
from servogen.codegen.cache import trusted_folder, verified
from servogen.errors import CompilerError
from servogen.util.atomic import atomic_path, write_text
from servogen.util.process_caches import process_cache


def have_compiler() -> bool:
    """Whether :func:`~servogen.codegen.c_code.find_compiler` finds a C compiler (or ``$CC``
    names one: compiling then says what is wrong with it).

    Returns
    -------
    bool
        Whether one is found.
    """
    try:
        find_compiler()
    except CompilerError:
        # a $CC that is not there is still a compiler asked for: compiling says why not
        return bool(os.environ.get("CC"))
    return True


def compile_function(f: ca.Function, build_dir: str | Path, name: str | None = None,
                     flags: Sequence[str] = ("-O3",),
                     functions: Sequence[ca.Function] = ()) -> ca.Function | tuple[ca.Function, ...]:
    """Generate C for ``f`` (and ``functions``), compile it into ``build_dir`` and return
    ``casadi.external`` of ``f`` (with ``functions``: a tuple, ``f``'s first).

    The library is cached by the hash of its C source and flags
    (``build_dir/<name>-<hash>/lib<name>.so``, copied to ``build_dir/lib<name>.so``): the
    same function is compiled once, and a changed one never loads a stale library.

    Parameters
    ----------
    f : casadi.Function
        The function.
    build_dir : str or Path
        The build folder.
    name : str, optional
        The library's name (default ``f``'s).
    flags : sequence of str
        The compiler flags.
    functions : sequence of casadi.Function
        More functions in the same library.

    Returns
    -------
    casadi.Function or tuple of casadi.Function
        The compiled function(s).

    Raises
    ------
    CompilerError
        No C compiler, the compiler failed (its output is in the message), or the build
        folder cannot be written.
    """
    lib = compile_library(f, build_dir, name=name, flags=flags, functions=functions)
    ext = ca.external(f.name(), lib)
    if functions:
        return (ext,) + tuple(ca.external(g.name(), lib) for g in functions)
    return ext


_HASHES = process_cache("codegen.compile.source_hashes")
"""modules (None: the whole package) -> their SHA-256."""


def source_hash(modules: Iterable[str] | None = None) -> str:
    """SHA-256 of servogen's code, computed once per process: with ``modules=None`` every
    ``.py`` and template file of the installed package (what every compiled library's
    cache key holds: a module that shapes a graph can never be left off a list), else the
    text of the given modules (a plugin's own, outside the package).

    Parameters
    ----------
    modules : iterable of str, optional
        Module names (default the whole package).

    Returns
    -------
    str
        The hash.
    """
    modules = None if modules is None else tuple(modules)
    if modules not in _HASHES:
        h = hashlib.sha256()
        if modules is None:
            root = Path(__file__).resolve().parents[1]  # the servogen package
            for f in sorted(root.rglob("*")):
                if f.suffix in (".py", ".in") and "__pycache__" not in f.parts:
                    h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
        else:
            for mod in modules:
                spec = importlib.util.find_spec(mod)
                if spec is None or spec.origin is None:  # was an AttributeError/TypeError
                    raise CompilerError(f"cannot key a compiled library by module {mod!r}: it "
                                        "has no source file; define it in a module file")
                h.update(Path(spec.origin).read_bytes())
        _HASHES[modules] = h.hexdigest()
    return _HASHES[modules]


_LOADED = process_cache("codegen.compile.loaded")
"""(key, build folder) -> the loaded library's function, once per process."""


@overload
def cached_function(key: str, build: Callable[[], ca.Function], build_dir: str | Path, name: str,
                    flags: Sequence[str] = ..., also: None = None) -> ca.Function: ...


@overload
def cached_function(key: str, build: Callable[[], ca.Function], build_dir: str | Path, name: str,
                    flags: Sequence[str] = ..., *,
                    also: Callable[[], Iterable[ca.Function]]) -> tuple[ca.Function, ...]: ...


def cached_function(key: str, build: Callable[[], ca.Function], build_dir: str | Path, name: str,
                    flags: Sequence[str] = ("-O3",),
                    also: Callable[[], Iterable[ca.Function]] | None = None,
                    ) -> ca.Function | tuple[ca.Function, ...]:
    """The compiled function of structure ``key``, loaded once per process.

    ``build()`` returns the ``casadi.Function``; it is called (and its C generated and
    compiled, by :func:`compile_library`) only when no process has built the library
    for ``key`` before: ``build_dir/index-<key>.txt`` names the library of each key, so
    a later process loads it without building the graph or generating C. ``key`` must
    change whenever the generated code would (the caller hashes what the graph depends
    on).

    ``also()``, when given, returns more functions compiled into the same library (the same
    C math, so their results agree bit for bit with ``F``'s); the result is then the tuple
    ``(F, *others)``.

    Parameters
    ----------
    key : str
        The structure's key.
    build : callable
        Returns the function.
    build_dir : str or Path
        The build folder.
    name : str
        The library's name.
    flags : sequence of str
        The compiler flags.
    also : callable, optional
        Returns more functions for the same library.

    Returns
    -------
    casadi.Function or tuple of casadi.Function
        ``F``, or ``(F, *others)``.
    """
    def load(lib: str, names: Sequence[str]) -> ca.Function | tuple[ca.Function, ...]:
        F = tuple(ca.external(nm, lib) for nm in names)
        return F if also is not None else F[0]

    return cached_library(key, build, build_dir, name, load, flags=flags, also=also)


def cached_library(key: str, build: Callable[[], ca.Function], build_dir: str | Path, name: str,
                   load: Callable[[str, Sequence[str]], Any], flags: Sequence[str] = ("-O3",),
                   also: Callable[[], Iterable[ca.Function]] | None = None,
                   extra_c: Callable[[ca.Function], str] | None = None) -> Any:
    """``load(library path, function names)`` of the library of structure ``key``, once
    per process; :func:`cached_function` without the choice of how to load it.

    The library is built (``build()``, ``also()``, :func:`compile_library`) only when no
    index names one for ``key``; ``extra_c(f)``, when given, returns C appended to the
    generated source of ``f = build()`` (a driver calling it, say).

    Parameters
    ----------
    key : str
        The structure's key.
    build : callable
        Returns the function.
    build_dir : str or Path
        The build folder.
    name : str
        The library's name.
    load : callable
        ``load(path, names)``.
    flags : sequence of str
        The compiler flags.
    also : callable, optional
        Returns more functions for the same library.
    extra_c : callable, optional
        ``extra_c(f)``: C appended to the source.

    Returns
    -------
    object
        What ``load`` returns.
    """
    build_dir = Path(build_dir)
    key = hashlib.sha256(" ".join((key, source_hash(), *flags, *libm_flags()))
                         .encode()).hexdigest()[:16]
    hit = _LOADED.get((key, str(build_dir)))
    if hit is not None:
        return hit
    index = trusted_folder(build_dir) / f"index-{key}.txt"
    out = None
    lib = _indexed(index, build_dir)
    if lib is not None:
        names = lib[0]
        if also is None or len(names) > 1:
            out = load(lib[1], names)
    if out is None:
        f = build()
        others = tuple(also()) if also is not None else ()
        lib = compile_library(f, build_dir, name=name, flags=flags, functions=others,
                              extra_c=extra_c(f) if extra_c is not None else "")
        names = [g.name() for g in (f, *others)]
        out = load(lib, names)
        try:
            write_text(index, " ".join(names) + f"\n{lib}\n")
        except OSError as e:
            raise CompilerError(f"writing {index}: {e.strerror or e}; choose a writable "
                                "build folder") from None
    _LOADED[(key, str(build_dir))] = out
    return out


def _indexed(index, build_dir):
    """``(function names, library)`` an index file names, when the library lies in
    ``build_dir`` and matches its seal (:func:`~servogen.codegen.cache.verified`: a
    planted or changed library is never loaded); else ``None``."""
    try:
        if index.is_symlink() or not index.is_file():
            return None
        names, _, lib = index.read_text().partition("\n")
    except (OSError, UnicodeDecodeError):
        return None
    names, lib = names.split(), Path(lib.strip())
    try:
        inside = lib.resolve().parent.parent == build_dir.resolve()
    except OSError:
        return None
    if not names or not inside or not verified(lib):
        return None
    return names, str(lib)


def compile_library(f: ca.Function, build_dir: str | Path, name: str | None = None,
                    flags: Sequence[str] = ("-O3",), functions: Sequence[ca.Function] = (),
                    extra_c: str = "") -> str:
    """:func:`compile_function` without loading: the absolute path of the library
    (``extra_c``: C appended to the generated source).

    Parameters
    ----------
    f : casadi.Function
        The function.
    build_dir : str or Path
        The build folder.
    name : str, optional
        The library's name.
    flags : sequence of str
        The compiler flags.
    functions : sequence of casadi.Function
        More functions in the same library.
    extra_c : str
        C appended to the source.

    Returns
    -------
    str
        The library's path.
    """
    name = name or f.name()
    try:
        find_compiler()
    except CompilerError as e:
        raise CompilerError(f"compiling {name}: {e}; or run without compiling (compile=False, "
                            "--no-compile)") from None
    build_dir = Path(build_dir)
    try:
        build_dir.mkdir(parents=True, exist_ok=True)
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(f)
        for g in functions:
            cg.add(g)
        with tempfile.TemporaryDirectory(dir=build_dir, prefix=f".{name}-") as tmpd:
            cg.generate(str(Path(tmpd)) + os.sep)
            src_tmp = Path(tmpd) / f"{name}.c"
            src_tmp.write_text(polish(src_tmp.read_text(), f"{name}_input_zeros", zeros_size([f, *functions]))
                               + extra_c)
            lib = compile_shared(src_tmp, build_dir, flags=tuple(flags))
            os.replace(src_tmp, build_dir / f"{name}.c")
        with atomic_path(build_dir / f"lib{name}.so") as tmp:
            shutil.copyfile(lib, tmp)
    except OSError as e:
        raise CompilerError(f"compiling {name} into {build_dir}: {e.strerror or e}; choose a "
                            "writable build folder") from None
    return str(Path(lib).resolve())
