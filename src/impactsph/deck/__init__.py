"""TOML deck -> validated, resolved configuration (INTERFACE.md section 3).

``load_deck(path_or_dict)`` returns a :class:`Deck` or raises :class:`DeckError`, whose
``str()`` is one line ``"<file>: <key>: <message>"`` naming the offending key as a
dotted/indexed path (``bodies[1].shape.radius``, ``materials.my_alloy.eos.c0``).

The :class:`Deck` mirrors the TOML: attribute names are the TOML key names
(``deck.time.end``, ``deck.sph.viscosity.alpha``, ``deck.bodies[0].shape.radius``), with
every default filled in. After loading:

- every body has a ``name`` (default ``"body<i>"``, i = its 0-based index) and a
  ``velocity`` with ``dimension`` components (default zeros);
- ``strength`` is always a model with a ``type`` (``"none"`` for hydrodynamic);
- ``deck.materials`` holds the deck's own ``[materials.NAME]`` tables *and* every library
  material a body uses, expanded under the name the body uses (so the deck is
  self-contained and :meth:`Deck.resolved_dict` round-trips);
- ``output.times`` is sorted, without duplicates.

All quantities SI. No physics here; checks that need geometry (overlapping bodies, a
body outside the kept side of every boundary) belong to setup.

The package: ``_base`` (the choice lists, DeckError, the scalar value types),
``material_tables`` (shapes, EOS, strength, failure, materials), ``sections`` (time,
sph, output, bodies, boundaries, regions), ``model`` (the Deck, its error translation,
load_deck, describe).
"""

from ._base import (
    AXES,
    BACKENDS,
    BOUNDARY_TYPES,
    DENSITY_METHODS,
    EOS_TYPES,
    FAILURE_TYPES,
    GEOMETRIES,
    KERNELS,
    NEIGHBOR_SEARCHES,
    PAIR_LOOPS,
    SHAPE_TYPES,
    SIDES,
    STRENGTH_TYPES,
    VISCOSITY_SWITCHES,
    DeckError,
    format_key,
)
from .material_tables import Material, _apply_base
from .model import Deck, describe, load_deck
from .sections import Body, Boundary, Output, Region, Sph, Time

__all__ = [
    "AXES", "BACKENDS", "BOUNDARY_TYPES", "DENSITY_METHODS", "EOS_TYPES", "FAILURE_TYPES",
    "GEOMETRIES", "KERNELS", "NEIGHBOR_SEARCHES", "PAIR_LOOPS", "SHAPE_TYPES", "SIDES",
    "STRENGTH_TYPES", "VISCOSITY_SWITCHES", "Body", "Boundary", "Deck", "DeckError", "Material",
    "Output", "Region", "Sph", "Time", "_apply_base", "describe", "format_key", "load_deck",
]
