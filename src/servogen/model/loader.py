"""Loading a generated model: ``servogen.load(robot, backend=...)``.

Three interchangeable backends behind one object:

- ``"compiled"``: the generated C compiled on demand (``-O3``) into an ignored build folder
  and loaded with ``casadi.external``;
- ``"casadi"``: the serialised ``casadi.Function`` files (SX interpreter);
- ``"sympy"``: ``lambdify`` of a fresh SymPy derivation (slow to load; for cross-checks).

``model.<function>(...)`` is the convenient, shape-checked numpy call;
``model.fast(name)`` gives preallocated, bound buffers for the per-sample path
(CasADi's buffer interface: well under a microsecond of overhead per call).
This module does not import SymPy unless the ``"sympy"`` backend is asked for.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from servogen.codegen.buffers import bind_buffer
from servogen.codegen.c_code import c_identifier, compile_shared
from servogen.codegen.cache import cache_root  # noqa: F401 - the per-user cache, here too
from servogen.errors import InputError, ModelNotFound, UnknownBackendError
from servogen.util.process_caches import process_cache

BACKENDS = ("compiled", "casadi", "sympy")
PRESETS_PACKAGE = "servogen.generated"  # the top-level generated/ of the sources: package data


def presets_root() -> Path:
    """The presets' generated models shipped with the package (``servogen.generated``: the
    sources' top-level ``generated/``, which ``make generate`` writes).

    Returns
    -------
    pathlib.Path
        The folder of the package ``servogen.generated``.
    """
    from importlib import resources

    return Path(str(resources.files(PRESETS_PACKAGE)))


def generated_root() -> Path:
    """Where preset artifacts live: ``$SERVOGEN_GENERATED`` or the packaged presets.

    Returns
    -------
    pathlib.Path
        ``$SERVOGEN_GENERATED`` if set, else :func:`presets_root`.
    """
    env = os.environ.get("SERVOGEN_GENERATED")
    return Path(env) if env else presets_root()


def build_root() -> Path:
    """Where compiled libraries go: ``$SERVOGEN_BUILD_DIR``, else ``build/`` in the per-user
    cache (:func:`cache_root`). Libraries are keyed by the hash of their C source, so one
    cache serves every model folder.

    Returns
    -------
    pathlib.Path
        The build folder.
    """
    env = os.environ.get("SERVOGEN_BUILD_DIR")
    return Path(env) if env else cache_root() / "build"


def is_name(robot: object) -> bool:
    """Whether ``robot`` is a plain name (``"a465_planar"``), not a path: a ``str`` with
    no folder separator that does not start with ``.`` (a ``Path`` is always a path).

    Parameters
    ----------
    robot : str or Path
        What the user gave.

    Returns
    -------
    bool
        True for a plain name.
    """
    return (isinstance(robot, str) and bool(robot) and not robot.startswith(".")
            and "/" not in robot and os.sep not in robot)


def search_path(robot: str | Path) -> list[Path]:
    """The folders :func:`load` tries for ``robot``, in order.

    A preset's name (``a465_planar``) resolves to ``$SERVOGEN_GENERATED/<name>`` if that is
    set, else to the packaged presets only: never to the working folder, so a planted or
    user-made ``./generated/<preset>`` is not compiled and loaded by a packaged scenario
    (docs/robustness.md). Another name is looked up in ``./<name>``,
    ``./generated/<name>`` (what ``servogen generate`` writes),
    ``$SERVOGEN_GENERATED/<name>`` and the packaged presets; a path is the folder itself.

    Parameters
    ----------
    robot : str or Path
        A name or a folder.

    Returns
    -------
    list of pathlib.Path
        The candidate folders, without repeats.
    """
    p = Path(str(robot))
    env = os.environ.get("SERVOGEN_GENERATED")
    if is_name(robot) and robot in _preset_names():
        out = [Path(env) / robot] if env else [presets_root() / robot]
    elif is_name(robot):
        out = [p, Path.cwd() / "generated" / robot] + ([Path(env) / robot] if env else [])
        out.append(presets_root() / robot)
    else:
        out = [p]
    seen, uniq = set(), []
    for c in out:
        if c not in seen:
            seen.add(c)
            uniq.append(c)
    return uniq


def resolve(robot: str | Path) -> Path:
    """The folder of the generated model ``robot``: the first of :func:`search_path` that holds
    ``manifest.json``.

    Parameters
    ----------
    robot : str or Path
        A name or a folder.

    Returns
    -------
    pathlib.Path
        The model's folder.

    Raises
    ------
    ModelNotFound
        No candidate holds a model (the message lists where it looked and what to run).
    """
    tried = search_path(robot)
    for cand in tried:
        if (cand / "manifest.json").is_file():
            return cand
    name = Path(str(robot)).name
    hint = (f"`servogen generate {name}`" if name in _preset_names()
            else f"`servogen generate {name}.toml` (your description; writes ./generated/<name>)")
    raise ModelNotFound(
        f"no generated model for {str(robot)!r} (looked in {', '.join(str(c) for c in tried)}); "
        f"run {hint} first, or give the folder that holds manifest.json"
    )


def content_hash(folder: str | Path) -> str:
    """SHA-256 over the files of a generated model folder (names and bytes, sorted by
    name): what ``summary.json`` records as the model a run used.

    Parameters
    ----------
    folder : str or Path
        A generated model's folder.

    Returns
    -------
    str
        The hexadecimal digest.
    """
    import hashlib

    h = hashlib.sha256()
    for f in sorted(Path(folder).iterdir()):
        if f.is_file() and not f.name.startswith("."):
            h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _preset_names() -> list[str]:
    try:
        from servogen.robots import preset_names

        return preset_names()
    except Exception:  # noqa: BLE001 - only for the hint in an error message
        return []


class FastFunction:
    """Preallocated, bound buffers of one function: ``f.inputs``, ``f.outputs``, ``f()``.

    Inputs are contiguous float64 arrays (vectors 1-D, matrices 2-D Fortran-ordered);
    outputs are views in the same layout. Nothing is allocated per call.

    Parameters
    ----------
    name : str
        The function's name (for messages).
    shapes_in, shapes_out : sequence of (int, int)
        The shape of each input and output.
    evaluate : callable, optional
        ``evaluate(flat_inputs, flat_outputs)``: computes the outputs in place (the
        interpreted backends).
    buffer_of : casadi.Function, optional
        A function whose CasADi buffer is bound to the arrays (the compiled backend).
    """

    def __init__(self, name: str, shapes_in: Sequence[tuple[int, int]],
                 shapes_out: Sequence[tuple[int, int]],
                 evaluate: Callable[[list[np.ndarray], list[np.ndarray]], None] | None = None,
                 buffer_of: ca.Function | None = None) -> None:
        self.name = name
        self._flat_in = [np.zeros(r * c) for r, c in shapes_in]
        self._flat_out = [np.zeros(r * c) for r, c in shapes_out]
        self.inputs = tuple(_view(a, s) for a, s in zip(self._flat_in, shapes_in))
        self.outputs = tuple(_view(a, s) for a, s in zip(self._flat_out, shapes_out))
        self._eval: Callable[[], object]
        if buffer_of is not None:
            self._buf, self._eval = bind_buffer(buffer_of, self._flat_in, self._flat_out)
        elif evaluate is not None:
            ev = evaluate
            self._eval = lambda: ev(self._flat_in, self._flat_out)
        else:
            raise TypeError(f"FastFunction {name}: give evaluate or buffer_of")
        # the copying call, unrolled for this number of inputs (see _arity_class); ``a.data``
        # is the array's memoryview
        for k, a in enumerate(self._flat_in):
            setattr(self, f"_mv{k}", a.data)
        self._out0 = self.outputs[0] if self.outputs else None
        self.__class__ = _arity_class(len(shapes_in))

    def __call__(self, *args):  # replaced per number of inputs by _arity_class
        """Evaluate: copy ``args`` into ``inputs`` (none: use them as they are) and compute.

        Parameters
        ----------
        *args : array_like
            One value per input, or none.

        Returns
        -------
        numpy.ndarray
            The first output (a view of ``outputs``, overwritten by the next call); ``None``
            when called without arguments.
        """
        raise NotImplementedError

    def _copy_in(self, args):
        """The general copy (lists, other dtypes, matrices): numpy assignment."""
        for dst, a in zip(self.inputs, args):
            dst[...] = a

    def _wrong_count(self, got):
        return TypeError(f"FastFunction {self.name} takes {len(self.inputs)} inputs (or none), got {got}")

    def __repr__(self):
        return f"<FastFunction {self.name}>"


_ARITY_CLASSES = process_cache("model.loader.arity_classes")
"""number of inputs -> the FastFunction subclass with a ``__call__`` of that arity."""
_CALL_TEMPLATE = """
def __call__(self, *args):
    if not args:
        self._eval()
        return None
    if len(args) != {n}:
        raise self._wrong_count(len(args))
    try:  # memoryview slice assignment: a plain memcpy for same-length float64 vectors
{copies}
    except (TypeError, ValueError):
        self._copy_in(args)
    self._eval()
    return self._out0
"""


def _arity_class(n: int) -> type:
    """A ``FastFunction`` subclass whose ``__call__`` copies ``n`` arguments unrolled.

    ``dst[...] = a`` in a ``zip`` loop costs about as much per input as the evaluation of
    a two-link function; assigning into prebuilt memoryviews of the flat buffers, one
    statement per input, is about a third cheaper. Anything a memoryview refuses
    (lists, other dtypes, matrices, wrong lengths) falls back to numpy assignment, which
    broadcasts or raises exactly as before.
    """
    cls = _ARITY_CLASSES.get(n)
    if cls is None:
        copies = "\n".join(f"        self._mv{k}[:] = args[{k}]" for k in range(n)) or "        pass"
        ns: dict = {}
        exec(_CALL_TEMPLATE.format(n=n, copies=copies), ns)  # noqa: S102 - fixed template
        cls = type(f"FastFunction{n}", (FastFunction,), {"__call__": ns["__call__"], "__slots__": ()})
        cls.__qualname__ = cls.__name__ = "FastFunction"
        _ARITY_CLASSES[n] = cls
    return cls


def _view(flat, shape):
    r, c = shape
    return flat if c == 1 else flat.reshape((r, c), order="F")


class Model:
    """A generated robot model: contract functions, layouts and nominal parameters.

    Parameters
    ----------
    path : str or Path
        The generated model's folder (holding ``manifest.json``).
    backend : {"compiled", "casadi", "sympy"}
        Which implementation evaluates the functions.
    """

    def __init__(self, path: str | Path, backend: str) -> None:
        if backend not in BACKENDS:
            raise UnknownBackendError(
                f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        self.path = Path(path)
        self.backend = backend
        self.manifest = json.loads((self.path / "manifest.json").read_text())
        man = self.manifest
        self.name = man["robot"]
        self.n = int(man["n"])
        self.planar = man["kind"] == "planar"
        lay = man["layouts"]
        self.pi_names = tuple(lay["pi"])
        self.theta_names = tuple(lay["theta"])
        self.theta_expressions = tuple(lay["theta_of_standard"])
        self.cam_names = tuple(lay["cam"])
        self.n_pi, self.n_theta = len(self.pi_names), len(self.theta_names)
        self.pi_nominal = np.array(man["pi_nominal"], float)
        self.theta_nominal = np.array(man["theta_nominal"], float)
        self.function_names = tuple(man["functions"])
        self._sig = man["functions"]
        self._serialised: dict[str, ca.Function] = {}
        self._impl: dict[str, object] = {}
        if backend == "compiled":
            c_file = self.path / f"{c_identifier(self.name)}.c"
            self.library = compile_shared(c_file, build_root())
        elif backend == "sympy":
            from servogen.model.sympy_backend import lambdified

            self._lambdified = lambdified(self.manifest)

    @property
    def content_hash(self) -> str:
        """SHA-256 of the model folder's files (:func:`content_hash`), computed once."""
        if "_content_hash" not in self.__dict__:
            self._content_hash = content_hash(self.path)
        return self._content_hash

    # ---- functions ----------------------------------------------------------------------
    def casadi(self, name: str) -> ca.Function:
        """The serialised ``casadi.Function`` (any backend): for composing new graphs.

        Parameters
        ----------
        name : str
            A contract function's name.

        Returns
        -------
        casadi.Function
            The function, as serialised in the model's folder.
        """
        self._check_name(name)
        if name not in self._serialised:
            self._serialised[name] = ca.Function.load(str(self.path / f"{name}.casadi"))
        return self._serialised[name]

    def _backend_function(self, name):
        if name not in self._impl:
            if self.backend == "compiled":
                self._impl[name] = ca.external(self._sig[name]["c_symbol"], str(self._library_of(name)))
            elif self.backend == "casadi":
                self._impl[name] = self.casadi(name)
            else:
                self._impl[name] = self._lambdified[name]
        return self._impl[name]

    def _library_of(self, name):
        """The compiled library holding ``name``: ``self.library`` (``<robot>.c``), or the
        library of the C file the manifest names for it (the derivatives'
        ``<robot>_derivatives.c``), compiled on first use."""
        c_name = self._sig[name].get("c_file")
        if c_name is None or c_name == f"{c_identifier(self.name)}.c":
            return self.library
        key = ("_library", c_name)
        if key not in self._impl:
            self._impl[key] = compile_shared(self.path / c_name, build_root())
        return self._impl[key]

    def _shapes(self, name, key):
        return [tuple(d["shape"]) for d in self._sig[name][key]]

    def fast(self, name: str) -> FastFunction:
        """Bound buffers for ``name`` (see :class:`FastFunction`).

        Parameters
        ----------
        name : str
            A contract function's name.

        Returns
        -------
        FastFunction
            A new set of bound buffers for it.
        """
        self._check_name(name)
        f = self._backend_function(name)
        shapes_in, shapes_out = self._shapes(name, "inputs"), self._shapes(name, "outputs")
        if isinstance(f, ca.Function):
            return FastFunction(name, shapes_in, shapes_out, buffer_of=f)

        def evaluate(ins, outs, f=f):
            args = [a if s[1] == 1 else a.reshape(s, order="F") for a, s in zip(ins, shapes_in)]
            res = f(*args)
            for o, r in zip(outs, res if len(outs) > 1 else (res,)):  # several outputs: a tuple
                o[:] = np.asarray(r, float).reshape(-1, order="F")

        return FastFunction(name, shapes_in, shapes_out, evaluate=evaluate)

    def call(self, name: str, *args: ArrayLike) -> np.ndarray | tuple[np.ndarray, ...]:
        """Shape-checked call: numpy in, numpy out (vectors 1-D, matrices 2-D).

        Parameters
        ----------
        name : str
            A contract function's name.
        *args : array_like
            Its inputs, in the contract's order.

        Returns
        -------
        numpy.ndarray or tuple of numpy.ndarray
            The output, or a tuple of them (copies).
        """
        self._check_name(name)
        sig = self._sig[name]
        if len(args) != len(sig["inputs"]):
            names = ", ".join(d["name"] for d in sig["inputs"])
            raise InputError(f"{self.name}.{name} takes {len(sig['inputs'])} inputs ({names}), got {len(args)}")
        fast = self._fast_cache(name)
        for a, d, dst in zip(args, sig["inputs"], fast.inputs):
            dst[...] = _checked(a, d, f"{self.name}.{name}")
        fast()
        return tuple(o.copy() for o in fast.outputs) if len(fast.outputs) > 1 else fast.outputs[0].copy()

    def _fast_cache(self, name):
        key = ("_call", name)
        if key not in self._impl:
            self._impl[key] = self.fast(name)
        return self._impl[key]

    def _check_name(self, name):
        if name not in self._sig:
            raise AttributeError(
                f"robot {self.name!r} has no function {name!r}; it has: {', '.join(self.function_names)}"
            )

    def __getattr__(self, name):
        sig = self.__dict__.get("_sig")
        if name.startswith("_") or sig is None:
            raise AttributeError(name)
        if name not in sig:
            self._check_name(name)  # AttributeError listing the functions
        fn = lambda *args: self.call(name, *args)
        fn.__name__ = name
        fn.__doc__ = self._doc(name)
        return fn

    def _doc(self, name):
        s = self._sig[name]
        ins = ", ".join(f"{d['name']}{tuple(d['shape'])}" for d in s["inputs"])
        outs = ", ".join(f"{d['name']}{tuple(d['shape'])}" for d in s["outputs"])
        return f"{name}({ins}) -> {outs}: {s['doc']}"

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self.function_names))

    def __repr__(self):
        return f"<servogen.Model {self.name!r} n={self.n} backend={self.backend!r} from {self.path}>"


def _checked(a, d, where) -> np.ndarray:
    r, c = d["shape"]
    kind = None
    try:
        arr = np.asarray(a)
        kind = arr.dtype.kind
        # strings, None (which float conversion would turn into nan), dates: not numbers;
        # complex: float conversion would drop the imaginary part with only a warning
        if kind not in "biuf" and (kind != "O" or any(v is None for v in arr.flat)):
            raise TypeError
        arr = arr.astype(float, copy=False)
    except (TypeError, ValueError):
        what = "real, got complex values" if kind == "c" else f"numeric, got {type(a).__name__}"
        raise InputError(f"{where}: input {d['name']!r} must be {what} {a!r:.60}") from None
    ok = arr.shape == (r, c) or (c == 1 and arr.shape in ((r,), (r, 1))) or (r * c == 1 and arr.size == 1)
    if not ok:
        want = f"({r},)" if c == 1 else f"({r}, {c})"
        raise InputError(f"{where}: input {d['name']!r} must have shape {want}, got {arr.shape}")
    if c == 1:
        return arr.reshape(-1)
    return arr.reshape(r, c)


def load(robot: str | Path, backend: str = "compiled") -> Model:
    """Load a generated model by name or by the path of a ``generated/<robot>`` folder.

    A preset's name resolves to the presets shipped in the package (or
    ``$SERVOGEN_GENERATED/<name>`` if set), never to the working folder; another name is
    looked up in ``./generated/<name>`` (what ``servogen generate`` writes),
    ``$SERVOGEN_GENERATED/<name>`` if set, then the package (:func:`search_path`); compiled libraries are built in the per-user cache
    (:func:`build_root`).

    Parameters
    ----------
    robot : str or Path
        A name (``"a465_planar"``, ``"pelican"``, ``"puma560"``, ``"my_arm"``) or a folder
        holding ``manifest.json``.
    backend : {"compiled", "casadi", "sympy"}
        Which implementation evaluates the functions (see the module docstring).

    Returns
    -------
    Model
        The model, its functions ready to call.
    """
    return Model(resolve(robot), backend)
