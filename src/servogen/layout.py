"""One packed vector of named blocks: :class:`Layout`.

Every vector servogen packs — a law's state ``x``, its parameters ``prm``, the inspection
output, the C controller's structs — is a sequence of named blocks of doubles, each a
scalar, a vector or a matrix stored column-major. A :class:`Layout` declares that sequence
once and gives everything the other code needs from it: sizes and slices, NumPy
:meth:`~Layout.pack` / :meth:`~Layout.unpack`, the CasADi :meth:`~Layout.split` /
:meth:`~Layout.join` of a symbolic vector, and the rows of a C struct
(:meth:`~Layout.c_rows`). Writing a layout twice (once for packing, once for the graph,
once for C) is how a silent mismatch starts; with one object it cannot.

Imports only NumPy (CasADi only inside :meth:`~Layout.split`, :meth:`~Layout.join` and
:meth:`~Layout.symbol`); knows nothing of laws, robots or C files.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from math import prod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Block:
    """One named block: ``shape`` ``()`` (a scalar), ``(n,)`` or ``(rows, cols)``.

    Attributes
    ----------
    name : str
        A C identifier (it names a struct member).
    shape : tuple of int
        The block's shape (``()``: a scalar).
    doc : str
        What the block holds, with its equation number (a comment in C).
    value : tuple of float
        Default values, packed (empty: none).
    """

    name: str
    shape: tuple[int, ...] = ()
    doc: str = ""
    value: tuple[float, ...] = ()

    @property
    def size(self) -> int:
        """Number of doubles."""
        return int(prod(self.shape)) if self.shape else 1

    def c_decl(self) -> str:
        """``double name;`` or ``double name[size];``.

        Returns
        -------
        str
            The declaration.
        """
        return f"double {self.name};" if not self.shape else f"double {self.name}[{self.size}];"


@dataclass(frozen=True)
class Layout:
    """A packed vector: its blocks in order.

    Parameters
    ----------
    blocks : tuple of Block
        In packed order; names unique.

    Examples
    --------
    >>> L = Layout.of(("y_hat", (2,)), ("P_f", (2, 3)), ("t0", ()))
    >>> L.size, L.slices["P_f"]
    (9, slice(2, 8, None))
    """

    blocks: tuple[Block, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        names = [b.name for b in self.blocks]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"Layout: block names {dup} appear twice")
        object.__setattr__(self, "blocks", tuple(self.blocks))

    @classmethod
    def of(cls, *items: tuple[Any, ...] | Block) -> Layout:
        """A layout from ``(name, shape)`` or ``(name, shape, doc)`` tuples, or Blocks.

        Parameters
        ----------
        *items : tuple or Block
            The blocks, in order.

        Returns
        -------
        Layout
            The layout.
        """
        return cls(tuple(b if isinstance(b, Block) else Block(*b) for b in items))

    def __add__(self, other: Layout) -> Layout:
        return Layout(self.blocks + other.blocks)

    def __iter__(self) -> Iterator[Block]:
        return iter(self.blocks)

    def __len__(self) -> int:
        return len(self.blocks)

    def __contains__(self, name: object) -> bool:
        return any(b.name == name for b in self.blocks)

    def __getitem__(self, name: str) -> Block:
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(f"no block {name!r} in the layout ({', '.join(self.names)})")

    @property
    def names(self) -> tuple[str, ...]:
        """The block names, in order."""
        return tuple(b.name for b in self.blocks)

    @property
    def sizes(self) -> dict[str, int]:
        """Name -> number of doubles."""
        return {b.name: b.size for b in self.blocks}

    @property
    def shapes(self) -> dict[str, tuple[int, ...]]:
        """Name -> shape."""
        return {b.name: b.shape for b in self.blocks}

    @cached_property  # the blocks are frozen: computed once per layout
    def slices(self) -> dict[str, slice]:
        """Name -> ``slice`` in the packed vector."""
        out: dict[str, slice] = {}
        i = 0
        for b in self.blocks:
            out[b.name] = slice(i, i + b.size)
            i += b.size
        return out

    @cached_property
    def size(self) -> int:
        """Length of the packed vector."""
        return sum(b.size for b in self.blocks)

    def defaults(self) -> np.ndarray:
        """The packed default values (every block must have them).

        Returns
        -------
        numpy.ndarray
            The vector.
        """
        missing = [b.name for b in self.blocks if len(b.value) != b.size]
        if missing:
            raise ValueError(f"Layout: no default values for {missing}")
        return np.array([v for b in self.blocks for v in b.value], float)

    # ------------------------------------------------------------------ NumPy
    def pack(self, values: Mapping[str, ArrayLike]) -> np.ndarray:
        """The packed vector of ``values`` (name -> array of the block's shape; matrices
        column-major). Every block must be given.

        Parameters
        ----------
        values : mapping
            Name -> value.

        Returns
        -------
        numpy.ndarray
            The packed vector.
        """
        missing = [n for n in self.names if n not in values]
        if missing:
            raise KeyError(f"Layout.pack: missing {missing}")
        out = np.empty(self.size)
        for b, sl in zip(self.blocks, self.slices.values()):
            v = np.asarray(values[b.name], float)
            if v.size != b.size:
                raise ValueError(f"Layout.pack: {b.name} has {v.size} values, the layout "
                                 f"{b.size} (shape {b.shape})")
            out[sl] = np.ravel(v, order="F")
        return out

    def unpack(self, x: ArrayLike) -> dict[str, Any]:
        """Name -> a copy of the block's values in ``x`` (a float for a scalar block,
        arrays of the block's shape otherwise).

        Parameters
        ----------
        x : array_like
            A packed vector.

        Returns
        -------
        dict
            Name -> value (a float, or an array of the block's shape).
        """
        x = np.asarray(x, float)
        if x.shape[0] < self.size:
            raise ValueError(f"Layout.unpack: {x.shape[0]} values, the layout needs {self.size}")
        out: dict[str, Any] = {}
        for b, sl in zip(self.blocks, self.slices.values()):
            v = x[sl]
            out[b.name] = float(v[0]) if not b.shape else v.reshape(b.shape, order="F").copy()
        return out

    # ------------------------------------------------------------------ CasADi
    def symbol(self, name: str) -> tuple[Any, dict[str, Any]]:
        """A CasADi SX vector of the layout's size, and :meth:`split` of it.

        Parameters
        ----------
        name : str
            The symbol's name.

        Returns
        -------
        tuple
            ``(casadi.SX, dict)``: the vector and its blocks by name.
        """
        import casadi as ca

        v = ca.SX.sym(name, self.size)
        return v, self.split(v)

    def split(self, x: Any) -> dict[str, Any]:
        """Name -> the block of the CasADi vector ``x`` (matrices reshaped column-major,
        as CasADi stores them).

        Parameters
        ----------
        x : casadi.SX or casadi.MX
            A vector of the layout's size.

        Returns
        -------
        dict
            Name -> block.
        """
        import casadi as ca

        out: dict[str, Any] = {}
        for b, sl in zip(self.blocks, self.slices.values()):
            v = x[sl.start:sl.stop]
            out[b.name] = ca.reshape(v, *b.shape) if len(b.shape) == 2 else v
        return out

    def join(self, values: Mapping[str, Any]) -> Any:
        """The CasADi column of ``values`` (name -> CasADi value), in the layout's order;
        a missing or wrong-sized block is an error here, not a silent shift.

        Parameters
        ----------
        values : mapping
            Name -> CasADi value.

        Returns
        -------
        casadi.SX or casadi.MX
            The column.
        """
        import casadi as ca

        parts = []
        for b in self.blocks:
            if b.name not in values:
                raise KeyError(f"Layout.join: missing {b.name!r}")
            v = ca.vec(values[b.name])
            if v.numel() != b.size:
                raise ValueError(f"Layout.join: {b.name} has {v.numel()} values, the layout "
                                 f"{b.size}")
            parts.append(v)
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    # ------------------------------------------------------------------ C
    def c_rows(self) -> list[str]:
        """The members of a C struct of doubles, one per block, with the doc as a comment.

        Returns
        -------
        list of str
            The members.
        """
        return [f"{b.c_decl()}{f'  /* {b.doc} */' if b.doc else ''}" for b in self.blocks]
