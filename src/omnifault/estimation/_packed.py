"""Packed CasADi functions evaluated in place on preallocated NumPy buffers.

A packed function takes one dense input vector and returns one dense output vector; a
:class:`Layout` names the blocks of each. :meth:`Compiled.bind` gives fresh buffers with a NumPy
view per block and an ``evaluate()`` that runs the function through CasADi's buffer interface (no
argument conversion, no allocation): the way every filter of this package is stepped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from omnifault.codegen import compiled_function

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Layout:
    """Positions of named blocks (column-major ``rows x cols``) in a packed vector."""

    slots: dict[str, tuple[int, int, int]]
    size: int

    @staticmethod
    def of(blocks: list[tuple[str, int, int]]) -> Layout:
        slots: dict[str, tuple[int, int, int]] = {}
        off = 0
        for name, rows, cols in blocks:
            slots[name] = (off, rows, cols)
            off += rows * cols
        return Layout(slots, off)

    def symbols(self, v: ca.SX) -> dict[str, ca.SX]:
        return {
            name: ca.reshape(v[off : off + r * c], r, c) for name, (off, r, c) in self.slots.items()
        }

    def views(self, buf: FloatArray) -> dict[str, FloatArray]:
        """NumPy views ``(cols, rows)``: row ``h`` of a view is column ``h`` of the block."""
        out = {}
        for name, (off, r, c) in self.slots.items():
            out[name] = buf[off : off + r * c].reshape(c, r)
        return out

    def span(self, first: str, last: str) -> slice:
        """The part of the packed vector from block ``first`` to the end of block ``last``."""
        off, _, _ = self.slots[first]
        end, r, c = self.slots[last]
        return slice(off, end + r * c)


@dataclass(frozen=True)
class Binding:
    """Buffers of one bound packed function.

    Attributes
    ----------
    inp, out : dict of str to array
        Views of the input and output blocks (:meth:`Layout.views`).
    ibuf, obuf : 1-D arrays
        The packed input and output vectors themselves.
    evaluate : callable
        Runs the function: reads ``ibuf``, writes ``obuf``.
    """

    inp: dict[str, FloatArray]
    out: dict[str, FloatArray]
    ibuf: FloatArray
    obuf: FloatArray
    evaluate: Callable[[], None]


class Compiled:
    """A packed CasADi function evaluated in place on preallocated NumPy buffers.

    With ``native`` (default) the function is compiled to C once per machine
    (:func:`omnifault.codegen.compiled_function`; the same numbers, about ten times faster);
    ``fun`` keeps the symbolic function.
    """

    def __init__(self, fun: ca.Function, inp: Layout, out: Layout, native: bool = True) -> None:
        # the buffer interface moves nonzeros only: every entry must be structurally present
        if fun.nnz_in(0) != inp.size or fun.nnz_out(0) != out.size:
            raise RuntimeError(f"{fun.name()}: packed input/output must be dense")
        self.fun = fun
        self.native = compiled_function(fun) if native else fun
        self.inp_layout = inp
        self.out_layout = out

    def bind(self) -> Binding:
        """Fresh buffers, their views and the function that evaluates on them."""
        ibuf = np.zeros(self.inp_layout.size)
        obuf = np.zeros(self.out_layout.size)
        buf, trigger = self.native.buffer()
        # the SWIG typemap takes the buffer and its size from one memoryview
        buf.set_arg(0, memoryview(ibuf))  # type: ignore[call-arg, arg-type]
        buf.set_res(0, memoryview(obuf))  # type: ignore[call-arg, arg-type]

        def evaluate() -> None:
            trigger()

        # keep the CasADi buffer object alive as long as the closure lives
        evaluate.buffers = (buf, ibuf, obuf)  # type: ignore[attr-defined]
        return Binding(
            self.inp_layout.views(ibuf), self.out_layout.views(obuf), ibuf, obuf, evaluate
        )
