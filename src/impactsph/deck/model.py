"""The whole deck: its cross-checks, pydantic errors translated into DeckError,
load_deck and describe (impactsph.deck)."""

import os
import tomllib
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    Field,
    ValidationError,
    model_validator,
)

from .. import materials as _library
from ._base import (
    AXES,
    GEOMETRIES,
    DeckError,
    Text,
    _array_of_tables,
    _choice,
    _did_you_mean,
    _fail,
    _got,
    _int,
    _Model,
    _num,
    _vec,
    format_key,
)
from .material_tables import (
    Box,
    Cylinder,
    Material,
    Sphere,
    _apply_base,
)
from .sections import (
    _REGION_ENERGY_KEYS,
    _REGION_VELOCITY_KEYS,
    Body,
    Boundary,
    Output,
    Region,
    Sph,
    Time,
    _dimension,
)

# ------------------------------------------------------------------------------- deck


class Deck(_Model):
    """A validated deck; attribute names are the TOML key names (see module doc)."""

    title: Text = ""
    dimension: Annotated[int, BeforeValidator(_int), AfterValidator(_dimension)]
    geometry: Annotated[Literal["cartesian", "axisymmetric"], _choice("geometry", GEOMETRIES)] = (
        "cartesian"
    )
    time: Time
    sph: Sph = Field(default_factory=Sph)
    output: Output = Field(default_factory=Output)
    materials: dict[str, Material] = Field(default_factory=dict)
    bodies: Annotated[list[Body], _array_of_tables("bodies")]
    boundaries: Annotated[list[Boundary], _array_of_tables("boundaries")] = Field(
        default_factory=list
    )
    regions: Annotated[list[Region], _array_of_tables("regions")] = Field(default_factory=list)

    @model_validator(mode="before")
    @classmethod
    def _bases(cls, data: Any) -> Any:
        """``[materials.NAME] base = "LIBRARY_NAME"`` expanded before validation."""
        if not isinstance(data, Mapping) or not isinstance(data.get("materials"), Mapping):
            return data
        mats = data["materials"]
        if not any(isinstance(m, Mapping) and "base" in m for m in mats.values()):
            return data
        data = dict(data)
        data["materials"] = {n: _apply_base(n, m) if isinstance(m, Mapping) and "base" in m else m
                             for n, m in mats.items()}
        return data

    @model_validator(mode="after")
    def _resolve(self) -> "Deck":
        dim = self.dimension
        if self.geometry == "axisymmetric" and dim != 2:
            raise _fail(
                f"axisymmetric needs dimension 2 (x = r, y = z), deck has dimension {dim}",
                "geometry",
            )
        if self.geometry == "axisymmetric" and self.sph.corrected_kernel_gradient:
            raise _fail("is not available in an axisymmetric (r-z) deck", "sph",
                        "corrected_kernel_gradient")
        if not self.bodies:
            raise _fail("must have at least one body ([[bodies]])", "bodies")

        seen: dict[str, int] = {}
        for i, body in enumerate(self.bodies):
            loc = ("bodies", i)
            if body.name is None:
                body.name = f"body{i}"
            if body.name in seen:
                raise _fail(
                    f"duplicate body name {body.name!r} (also bodies[{seen[body.name]}])",
                    *loc,
                    "name",
                )
            seen[body.name] = i
            _check_shape(body.shape, dim, (*loc, "shape"))
            if body.velocity is None:
                body.velocity = [0.0] * dim
            _check_length(body.velocity, dim, (*loc, "velocity"))
            material = self._material(body.material, (*loc, "material"))
            if body.detonation is not None:
                if material.eos.type != "jwl":
                    raise _fail(
                        f"material {body.material!r} has eos {material.eos.type!r}; "
                        "a detonation needs a jwl eos",
                        *loc,
                        "detonation",
                    )
                for k, point in enumerate(body.detonation.points):
                    _check_length(point, dim, (*loc, "detonation", "points", k))
            if body.temperature is not None and material.specific_heat is None:
                raise _fail(
                    f"material {body.material!r} has no specific_heat to turn a temperature into energy",
                    *loc,
                    "temperature",
                )

        for j, boundary in enumerate(self.boundaries):
            if AXES.index(boundary.axis) >= dim:
                raise _fail(
                    f"axis {boundary.axis!r} needs dimension >= {AXES.index(boundary.axis) + 1}, "
                    f"deck has dimension {dim}",
                    "boundaries",
                    j,
                    "axis",
                )
            if self.geometry == "axisymmetric" and boundary.axis == "x":
                # the axis r = 0 is a boundary by itself; a plane normal to r makes
                # sense only as an outer wall or symmetry at r = R > 0 keeping r < R
                side = getattr(boundary, "side", "positive")
                if boundary.position <= 0.0 or side == "positive":
                    raise _fail(
                        "in an axisymmetric deck x is r >= 0 and the axis r = 0 is a boundary "
                        "by itself; a plane normal to r must lie at r > 0 with side = "
                        f'"negative" (an outer wall), got position {_num(boundary.position)}, '
                        f"side {side!r}",
                        "boundaries",
                        j,
                    )

        for j, region in enumerate(self.regions):
            _check_shape(region.shape, dim, ("regions", j, "shape"))
            if region.velocity is not None:
                _check_length(region.velocity, dim, ("regions", j, "velocity"))

        for k, t in enumerate(self.output.times):  # indices as written, before sorting
            if t > self.time.end:
                raise _fail(
                    f"must be <= time.end ({_num(self.time.end)}), got {_num(t)}",
                    "output",
                    "times",
                    k,
                )
        self.output.times = sorted(set(self.output.times))
        return self

    def _material(self, name: str, loc: tuple) -> Material:
        """The deck's material ``name``; a library one is expanded into ``self.materials``."""
        if name in self.materials:
            return self.materials[name]
        if _library.resolve_name(name) is None:
            deck_names = [n for n in self.materials]
            hint = _did_you_mean(name, deck_names) if deck_names else ""
            if not hint:
                suggestion = _library.suggest(name)
                hint = f" (did you mean {suggestion!r}?)" if suggestion else ""
            known = ", ".join(deck_names + _library.known_names())
            raise _fail(
                f"unknown material {name!r}{hint}; known: {known}; or define [materials.{name}]",
                *loc,
            )
        material = Material.model_validate(_library.get_material(name))
        self.materials[name] = material
        return material

    def resolved_materials(self) -> dict[str, dict]:
        """Every material a body uses, in order of first use (this order gives the
        integer material ids), as plain deck-form dicts with defaults filled in."""
        out: dict[str, dict] = {}
        for body in self.bodies:
            if body.material not in out:
                out[body.material] = self.materials[body.material].model_dump(exclude_none=True)
        return out

    def resolved_dict(self) -> dict:
        """The whole deck with every default filled in and the used library materials
        expanded into ``materials``; no None values (``tomli_w.dumps`` ready).
        ``load_deck(resolved_dict())`` gives an equal Deck."""
        return self.model_dump(exclude_none=True)

    def material_ids(self) -> dict[str, int]:
        """Material name -> integer id (order of first use by the bodies)."""
        return {name: i for i, name in enumerate(self.resolved_materials())}


def _check_length(v: list[float], dim: int, loc: tuple) -> None:
    if len(v) != dim:
        raise _fail(f"must have {dim} components (dimension = {dim}), got {len(v)}", *loc)


def _check_shape(shape: BaseModel, dim: int, loc: tuple) -> None:
    if isinstance(shape, Box):
        _check_length(shape.min, dim, (*loc, "min"))
        _check_length(shape.max, dim, (*loc, "max"))
    elif isinstance(shape, Sphere):
        _check_length(shape.center, dim, (*loc, "center"))
    elif isinstance(shape, Cylinder) and dim != 3:
        raise _fail(
            f"cylinder needs dimension 3, deck has dimension {dim} (use a box)", *loc, "type"
        )


# ------------------------------------------------------------------ error translation


def _unwrap(tp: Any) -> Any:
    while True:
        if get_origin(tp) is Annotated:
            tp = get_args(tp)[0]
            continue
        if get_origin(tp) in (Union, types.UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            if len(args) == 1:
                tp = args[0]
                continue
        return tp


def _union_tags(tp: Any) -> dict[str, type] | None:
    """Tag -> model for a discriminated union of models, else None."""
    if get_origin(tp) not in (Union, types.UnionType):
        return None
    tags = {}
    for member in get_args(tp):
        member = _unwrap(member)
        if (
            isinstance(member, type)
            and issubclass(member, BaseModel)
            and "type" in member.model_fields
        ):
            for tag in get_args(member.model_fields["type"].annotation):
                tags[tag] = member
    return tags


def _walk(loc: tuple) -> tuple[list, Any]:
    """Strip union tags from a pydantic loc; also return the type at its end."""
    tp: Any = Deck
    clean: list = []
    for el in loc:
        tp = _unwrap(tp)
        tags = _union_tags(tp) if tp is not None else None
        if tags is not None and isinstance(el, str) and el in tags:
            tp = tags[el]  # the tag of a discriminated union: not part of the key
            continue
        clean.append(el)
        if tp is None:
            continue
        origin = get_origin(tp)
        if origin is list and isinstance(el, int):
            tp = get_args(tp)[0]
        elif origin is dict:
            tp = get_args(tp)[1]
        elif isinstance(tp, type) and issubclass(tp, BaseModel) and el in tp.model_fields:
            tp = tp.model_fields[el].annotation
        else:
            tp = None
    return clean, _unwrap(tp) if tp is not None else None


def _translate(exc: ValidationError, file: str | None) -> DeckError:
    """The first error of a ValidationError as a one-line DeckError."""
    errors = exc.errors()
    first = errors[0]
    if first["type"] == "missing":
        # a misspelt key shows as 'missing' + 'extra' at the same place: report the typo
        for err in errors:
            if err["type"] == "extra_forbidden" and err["loc"][:-1] == first["loc"][:-1]:
                first = err
                break
    kind = first["type"]
    loc, _ = _walk(tuple(first["loc"]))
    value = first.get("input")
    ctx = first.get("ctx") or {}
    if kind == "deck":
        loc += list(ctx.get("subloc", ()))
        message = ctx["message"]
    elif kind == "missing":
        message = "required key is missing"
    elif kind == "extra_forbidden":
        _, parent = _walk(tuple(first["loc"][:-1]))
        allowed = (
            list(parent.model_fields)
            if isinstance(parent, type) and issubclass(parent, BaseModel)
            else []
        )
        word = str(first["loc"][-1])
        message = f"unknown key {word!r}"
        if allowed:
            message += f"{_did_you_mean(word, allowed)}; allowed: {', '.join(allowed)}"
    elif kind in ("model_type", "model_attributes_type", "dict_type", "mapping_type"):
        message = f"must be a table, got {_got(value)}"
    elif kind in ("list_type", "tuple_type"):
        message = f"must be an array, got {_got(value)}"
    else:
        message = f"{first['msg']}, got {_got(value)}"
    return DeckError(file, format_key(loc) or "(deck)", message)


# -------------------------------------------------------------------------- load_deck


def load_deck(source: "str | os.PathLike | Mapping | Deck") -> Deck:
    """Read and validate a deck from a TOML file path or an already-parsed dict.

    Raises DeckError (one line, naming file and key) for anything wrong: a missing or
    unreadable file (key ``(file)``), a TOML syntax error (key ``(toml)``), unknown keys,
    wrong types, missing keys, non-physical values, unknown materials, ...
    """
    if isinstance(source, Deck):
        return source
    file: str | None = None
    if isinstance(source, str | os.PathLike):
        path = Path(source)
        file = os.fspath(source)
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            raise DeckError(file, "(file)", "no such file") from None
        except IsADirectoryError:
            raise DeckError(file, "(file)", "is a directory, not a deck file") from None
        except OSError as err:
            raise DeckError(file, "(file)", f"cannot read: {err.strerror or err}") from None
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError:
            raise DeckError(file, "(toml)", "not UTF-8 text") from None
        except tomllib.TOMLDecodeError as err:
            raise DeckError(file, "(toml)", f"syntax error: {err}") from None
    elif isinstance(source, Mapping):
        data = dict(source)
    else:
        raise DeckError(
            None, "(deck)", f"expected a deck file path or a dict, got {type(source).__name__}"
        )
    try:
        return Deck.model_validate(data)
    except ValidationError as err:
        raise _translate(err, file) from None


# --------------------------------------------------------------------------- describe


def _shape_text(shape: BaseModel) -> str:
    if isinstance(shape, Box):
        return f"box {_vec(shape.min)} .. {_vec(shape.max)}"
    if isinstance(shape, Sphere):
        hollow = f", inner radius {_num(shape.inner_radius)}" if shape.inner_radius > 0 else ""
        return f"sphere at {_vec(shape.center)}, radius {_num(shape.radius)}{hollow}"
    hollow = f", inner radius {_num(shape.inner_radius)}" if shape.inner_radius > 0 else ""
    return (
        f"cylinder from {_vec(shape.base_center)} along {_vec(shape.axis)}, radius "
        f"{_num(shape.radius)}, length {_num(shape.length)}{hollow}"
    )


def describe(deck: Deck, particle_counts: "list[int] | None" = None) -> str:
    """A human summary of a deck for ``impactsph check`` (lengths in m, times in s).

    ``particle_counts`` (optional, one per body) are printed on the body lines.
    """
    lines = [deck.title or "(untitled deck)"]
    lines.append(
        f"  dimension {deck.dimension}, {deck.geometry}; end time {_num(deck.time.end)} s, cfl {_num(deck.time.cfl)}"
    )
    sph = deck.sph
    lines.append(
        f"  sph: {sph.kernel} kernel, h/dx {_num(sph.h_over_dx)}, "
        f"{'variable' if sph.variable_h else 'fixed'} h, {sph.density} density, "
        f"neighbor search {sph.neighbor_search}, viscosity alpha {_num(sph.viscosity.alpha)} "
        f"beta {_num(sph.viscosity.beta)}, artificial stress {_num(sph.artificial_stress.epsilon)}, "
        f"xsph {_num(sph.xsph)}"
    )
    lines.append(f"  bodies ({len(deck.bodies)}):")
    for i, body in enumerate(deck.bodies):
        mat = deck.materials[body.material]
        model = (
            mat.eos.type if mat.strength.type == "none" else f"{mat.eos.type} + {mat.strength.type}"
        )
        if mat.spall_strength is not None:
            model += f", spall at {_num(mat.spall_strength)} Pa"
        elif mat.failure is not None:
            model += (f", spall at {_num(mat.failure.strength)} Pa" if mat.failure.type == "spall"
                      else f", {mat.failure.type} failure")
        count = ""
        if particle_counts is not None and i < len(particle_counts):
            count = f", {particle_counts[i]} particles"
        line = (
            f"    [{i}] {body.name}: {body.material} ({model}), {_shape_text(body.shape)}, "
            f"spacing {_num(body.spacing)}{count}"
        )
        if any(v != 0.0 for v in body.velocity):
            line += f", velocity {_vec(body.velocity)} m/s"
        if body.detonation is not None:
            det = body.detonation
            line += f", detonated at {len(det.points)} point(s), t = {_num(det.time)} s"
        lines.append(line)
    if particle_counts is not None:
        lines.append(f"  particles: {sum(particle_counts)}")
    if deck.boundaries:
        lines.append(f"  boundaries ({len(deck.boundaries)}):")
        for b in deck.boundaries:
            lines.append(f"    {b.type} {b.axis} = {_num(b.position)}, keep {b.side} side")
    else:
        lines.append("  boundaries: none")
    if deck.regions:
        lines.append(f"  regions ({len(deck.regions)}):")
        for r in deck.regions:
            sets = [
                f"{k} {_vec(v) if isinstance(v, list) else _num(v)}"
                for k in _REGION_ENERGY_KEYS + _REGION_VELOCITY_KEYS
                if (v := getattr(r, k)) is not None
            ]
            lines.append(f"    {_shape_text(r.shape)}: {', '.join(sets)}")
    out = deck.output
    parts = []
    if out.times:
        parts.append("times " + _vec(out.times))
    if out.every is not None:
        parts.append(f"every {_num(out.every)} s")
    if out.checkpoint_every is not None:
        parts.append(f"checkpoint every {_num(out.checkpoint_every)} s")
    parts.append(f"stats every {out.stats_every} step(s)")
    lines.append("  output: " + ", ".join(parts))
    return "\n".join(lines)
