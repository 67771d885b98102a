"""Memory a file declares before it is read: refuse what cannot fit instead of swapping.

A NetCDF file states the shape and type of every variable in a few bytes of header; a
55 KB file may declare a 2000^3 field whose chunks were never written (read back as fill
values). Loading it would allocate what the header says, 15 GiB, on a shared machine.
Readers compare the declared size with the available memory first.
"""

from __future__ import annotations

from typing import Any

__all__ = ["declared_bytes", "load_refusal"]

#: Share of the available memory one load may take (the rest is for the work after it:
#: an analysis holds the field and a few temporaries of its size).
LOAD_SHARE = 0.5


def declared_bytes(ds: Any, expanded: tuple[str, ...] = ()) -> int:
    """Bytes the variables of a lazily opened Dataset take once loaded (as decoded).

    ``expanded`` names variables stored as one plane that are broadcast to the whole
    (z, y, x) field on reading (they count at the full size).
    """
    total = 0
    full = 1
    for dim in ("z", "y", "x"):
        full *= int(ds.sizes.get(dim, 1))
    for name, var in ds.variables.items():
        size = int(var.dtype.itemsize)
        count = full if name in expanded else int(var.size)
        total += size * count
    return total


def load_refusal(ds: Any, where: str, *, expanded: tuple[str, ...] = (),
                 available: int | None = None) -> str | None:
    """Why loading ``ds`` is refused (one line), or None if it fits.

    Parameters
    ----------
    ds : xarray.Dataset
        Opened lazily (nothing read yet).
    where : str
        The file, for the message.
    expanded : tuple of str
        Variables that grow to the whole field on reading.
    available : int, optional
        Bytes available; default: the machine's available memory.
    """
    if available is None:
        from .params import _available_memory

        available = _available_memory()
    need = declared_bytes(ds, expanded)
    allowed = int(LOAD_SHARE * available)
    if need <= allowed:
        return None
    dims = " x ".join(f"{int(n):,}" for n in (ds.sizes.get(d, 1) for d in ("z", "y", "x")))
    return (
        f"{where} declares variables of {need / 2**30:.1f} GiB (field {dims} points), more "
        f"than the {allowed / 2**30:.1f} GiB a load may take (half of the "
        f"{available / 2**30:.1f} GiB available); open it lazily with chunks={{'z': 16}}, "
        "or check the file: a header can declare sizes its data do not hold."
    )
