"""What a Cython pure-Python-mode module of mavkin needs of ``cython`` when it runs as
plain Python and Cython is not installed (pip built mavkin without a C compiler, so
Cython was only in the build's own environment). Compiled, ``import cython`` is the
compiler's and this module is never read. Only the names mavkin's kernels use."""

from __future__ import annotations

compiled = False

double = float
bint = bool
int = int  # noqa: A001 (the name is cython's)


def _same(x):
    return x


cclass = final = cfunc = ccall = inline = _same


def locals(**_types):  # noqa: A001
    return _same


def declare(_type=None, value=None, **_kwargs):
    """A number type's zero, as Cython's own shadow module gives; None for the rest."""
    return _type() if value is None and _type in (float, int, bool) else value
