"""The particle table: what every packer returns and every consumer takes.

A packer (stacked planes, direct 3D) produces a :class:`Particles` table; the sampler,
the per-particle variables of a sample Dataset, the continuous geometry and the meshes
read it, whatever made it. A particle is an ellipsoid with centre (x, y, z), semi-axes
``a`` >= ``b`` in the horizontal plane and ``c`` along z, its major axis turned by
``angle`` (radians, counter-clockwise from x) about the vertical; a sphere has
a = b = c = r and angle 0. ``plane`` and ``generation`` say where it came from (-1
where that does not apply).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["Particles"]

_FLOAT = ("x", "y", "z", "a", "b", "c", "angle")
_INT = ("plane", "generation")


@dataclass(frozen=True, slots=True)
class Particles:
    """A table of ellipsoidal particles (lengths in mm, angles in radians).

    Parameters
    ----------
    x, y, z : numpy.ndarray
        Centres, mm.
    a, b : numpy.ndarray
        Horizontal semi-axes, mm (``a`` along the direction ``angle``).
    c : numpy.ndarray
        Vertical semi-axis, mm.
    angle : numpy.ndarray
        Direction of the ``a`` axis, radians counter-clockwise from the x axis.
    plane, generation : numpy.ndarray of int32
        Packing plane and generation of each particle; -1 where it does not apply.

    Examples
    --------
    >>> import numpy as np
    >>> p = Particles.spheres(np.zeros(2), np.zeros(2), np.array([0.0, 1.0]), np.ones(2))
    >>> len(p), p.is_spherical
    (2, True)
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    angle: np.ndarray
    plane: np.ndarray
    generation: np.ndarray

    def __post_init__(self) -> None:
        n = np.asarray(self.x).size
        # One input array given for several columns (a = b = c = r) stays one array, so
        # that a table of spheres is known as one by identity, without comparing.
        done: dict[int, tuple[object, np.ndarray]] = {}  # id -> (input kept alive, array)
        for name in _FLOAT + _INT:
            dtype = np.float64 if name in _FLOAT else np.int32
            given = getattr(self, name)
            if id(given) in done and done[id(given)][1].dtype == dtype:
                object.__setattr__(self, name, done[id(given)][1])
                continue
            value = np.asarray(given, dtype=dtype)
            value = np.ascontiguousarray(value if value.ndim == 1 else value.ravel())
            done[id(given)] = (given, value)
            if value.size != n:
                raise ValueError(
                    f"Particles: {name} has {value.size} values but x has {n}; give one value "
                    "per particle."
                )
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ construction
    @classmethod
    def spheres(
        cls,
        x: np.ndarray,
        y: np.ndarray,
        z: np.ndarray,
        r: np.ndarray,
        *,
        plane: np.ndarray | None = None,
        generation: np.ndarray | None = None,
    ) -> Particles:
        """A table of spheres of radii ``r``."""
        r = np.asarray(r, dtype=np.float64).ravel()
        none = np.full(r.size, -1, dtype=np.int32)
        return cls(
            x=x, y=y, z=z, a=r, b=r, c=r, angle=np.zeros(r.size),
            plane=none if plane is None else plane,
            generation=none if generation is None else generation,
        )

    @classmethod
    def concatenate(cls, tables: list[Particles]) -> Particles:
        """One table of all rows of ``tables``, in order."""
        if not tables:
            return cls.spheres(np.empty(0), np.empty(0), np.empty(0), np.empty(0))
        return cls(**{f.name: np.concatenate([getattr(t, f.name) for t in tables])
                      for f in fields(cls)})

    # ------------------------------------------------------------------ views
    def __len__(self) -> int:
        return int(self.x.size)

    @property
    def is_spherical(self) -> bool:
        """True when every particle is a sphere (a = b = c)."""
        if self.a is self.b and self.a is self.c:  # a table made by spheres(): one array
            return True
        return bool(np.array_equal(self.a, self.b) and np.array_equal(self.a, self.c))

    @property
    def r(self) -> np.ndarray:
        """Radii of a table of spheres; ValueError if some particle is not a sphere."""
        if not self.is_spherical:
            raise ValueError("Particles.r: the table holds ellipsoids; use a, b and c.")
        return self.a

    @property
    def bounding_radius(self) -> np.ndarray:
        """Radius of the smallest centred sphere holding each particle, mm."""
        return np.maximum(np.maximum(self.a, self.b), self.c)

    @property
    def centres(self) -> np.ndarray:
        """Centres as an (n, 3) array of (x, y, z), mm."""
        return np.column_stack([self.x, self.y, self.z])

    def volume(self) -> np.ndarray:
        """Volume of each particle, mm^3."""
        return 4.0 / 3.0 * np.pi * self.a * self.b * self.c

    def select(self, keep: np.ndarray) -> Particles:
        """The rows where ``keep`` (bool mask or index array) selects.

        A table of spheres stays one of spheres sharing one radius array.
        """
        keep = np.asarray(keep)
        if keep.dtype == bool:  # one pass over the mask, not one per column
            if keep.shape != self.x.shape:
                raise ValueError(
                    f"Particles.select: a mask of {keep.size} values for {len(self)} "
                    "particles; give one value per particle."
                )
            keep = np.flatnonzero(keep)
        if self.a is self.b and self.a is self.c:
            r = self.a[keep]
            return Particles(x=self.x[keep], y=self.y[keep], z=self.z[keep], a=r, b=r, c=r,
                             angle=self.angle[keep], plane=self.plane[keep],
                             generation=self.generation[keep])
        return Particles(**{f.name: getattr(self, f.name)[keep] for f in fields(self)})

    def shifted(self, dz: float) -> Particles:
        """The same table with every z moved by ``dz`` mm."""
        return Particles(**{f.name: getattr(self, f.name) for f in fields(self)} | {
            "z": self.z + dz})

    # ------------------------------------------------------------------ Dataset variables
    def to_variables(self) -> dict[str, np.ndarray]:
        """Arrays for the sample Dataset's ``particle_*`` variables (dim ``particle``).

        Spheres keep the historical layout (``particle_r``); ellipsoids add the semi-axes
        and the angle.
        """
        out = {"x": self.x, "y": self.y, "z": self.z}
        if self.is_spherical:
            out["r"] = self.a
        else:
            out |= {"a": self.a, "b": self.b, "c": self.c, "angle": self.angle}
        out |= {"plane": self.plane, "generation": self.generation}
        return out

    @classmethod
    def from_variables(cls, data: Mapping[str, np.ndarray]) -> Particles:
        """Inverse of :meth:`to_variables`; reads both the sphere and the ellipsoid layout.

        ``data`` maps names without the ``particle_`` prefix (or a Dataset-like mapping
        with it) to arrays.
        """
        def get(name: str) -> np.ndarray | None:
            for key in (f"particle_{name}", name):
                if key in data:
                    return np.asarray(data[key])
            return None

        x, y, z = get("x"), get("y"), get("z")
        if x is None or y is None or z is None:
            raise ValueError(
                "the sample has no particle table (particle_x, particle_y, particle_z); "
                "it was saved without particles (a study's keep_particles = false) or is a "
                "CT scan. Generate it again with the particles kept."
            )
        n = x.size
        none = np.full(n, -1, dtype=np.int32)
        plane, generation = get("plane"), get("generation")
        plane = none if plane is None else plane
        generation = none if generation is None else generation
        r = get("r")
        if r is not None:
            return cls.spheres(x, y, z, r, plane=plane, generation=generation)
        a, b, c, angle = get("a"), get("b"), get("c"), get("angle")
        if a is None or b is None or c is None:
            raise ValueError(
                "the particle table has neither particle_r nor particle_a/b/c; the file is "
                "not an isa-data sample with particles."
            )
        return cls(x=x, y=y, z=z, a=a, b=b, c=c,
                   angle=np.zeros(n) if angle is None else angle,
                   plane=plane, generation=generation)
