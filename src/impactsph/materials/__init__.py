"""The material library: ``library.toml`` (parameters with their sources) and its loader.

A material is a plain dict in exactly the form of a deck's ``[materials.NAME]`` table
(INTERFACE.md section 3)::

    {"density": 2785.0,                       # [kg/m^3]
     "specific_heat": 863.0,                  # [J/(kg K)], absent for some gases/explosives
     "eos": {"type": "mie_gruneisen", "c0": 5328.0, "s": 1.338, "gamma0": 2.0},
     "strength": {"type": "johnson_cook", "shear_modulus": 28.6e9, ...},
     "source": "...",                         # free text
     "sources": {"density": "...", "eos": "...", "strength.melt_temperature": "..."}}

``strength`` is always a table here (``{"type": "none"}`` for hydrodynamic materials).
Library entries may have ``aliases`` (other names a deck may use) and
``johnson_cook_failure`` (sourced Johnson-Cook fracture constants D1..D5 with a ``status``
"seen"/"unverified" and per-constant ``sources``, read by :func:`failure_constants` for a
deck material ``base = NAME`` with ``failure = {type = "johnson_cook"}``); neither is part
of the material dict (a library material by itself has no failure model). Names are
case-sensitive.
"""

from __future__ import annotations

import copy
import difflib
import tomllib
from functools import lru_cache
from importlib import resources

__all__ = ["load_library", "get_material", "resolve_name", "known_names", "describe", "UNITS",
           "failure_constants"]

#: unit of every material parameter, by key (the same in every EOS/strength table)
UNITS: dict[str, str] = {
    "density": "kg/m^3",
    "specific_heat": "J/(kg K)",
    "gamma": "-",
    "c0": "m/s",
    "s": "-",
    "gamma0": "-",
    "pressure_min": "Pa",
    "spall_strength": "Pa",
    "A": "Pa",
    "B": "Pa",
    "R1": "-",
    "R2": "-",
    "omega": "-",
    "e0": "J/kg",
    "D_cj": "m/s",
    "rho0": "kg/m^3",
    "E0": "J/kg",
    "E_iv": "J/kg",
    "E_cv": "J/kg",
    "a": "-",
    "b": "-",
    "alpha": "-",
    "beta": "-",
    "shear_modulus": "Pa",
    "yield_stress": "Pa",
    "n": "-",
    "C": "-",
    "m": "-",
    "reference_strain_rate": "1/s",
    "melt_temperature": "K",
    "room_temperature": "K",
    "strength": "Pa",
    "D1": "-",
    "D2": "-",
    "D3": "-",
    "D4": "-",
    "D5": "-",
    "eps_dot0": "1/s",
    "weibull_k": "1/m^3",
    "weibull_m": "-",
    "seed": "-",
}


_FAILURE_CONSTANTS: dict[str, dict[str, dict]] = {}  # canonical name -> model type -> table


@lru_cache(maxsize=1)
def _raw_library() -> tuple[dict[str, dict], dict[str, str]]:
    """(materials by canonical name without 'aliases', alias -> canonical name)."""
    text = resources.files(__name__).joinpath("library.toml").read_text(encoding="utf-8")
    data = tomllib.loads(text)
    materials: dict[str, dict] = {}
    aliases: dict[str, str] = {}
    for name, entry in data.items():
        entry = dict(entry)
        jc = entry.pop("johnson_cook_failure", None)
        if jc is not None:
            _FAILURE_CONSTANTS.setdefault(name, {})["johnson_cook"] = jc
        for alias in entry.pop("aliases", []):
            if alias in data or alias in aliases:
                raise RuntimeError(f"library.toml: alias {alias!r} of {name!r} is not unique")
            aliases[alias] = name
        if isinstance(entry.get("strength"), str):
            entry["strength"] = {"type": entry["strength"]}
        entry.setdefault("strength", {"type": "none"})
        materials[name] = entry
    return materials, aliases


def load_library() -> dict[str, dict]:
    """Every library material by canonical name, as deck-form dicts (a fresh copy)."""
    return copy.deepcopy(_raw_library()[0])


def known_names(include_aliases: bool = False) -> list[str]:
    """Canonical library names in library order (then the aliases, if asked)."""
    materials, aliases = _raw_library()
    names = list(materials)
    if include_aliases:
        names += list(aliases)
    return names


def resolve_name(name: str) -> str | None:
    """Canonical library name for ``name`` (a canonical name or an alias), else None."""
    materials, aliases = _raw_library()
    if name in materials:
        return name
    return aliases.get(name)


def suggest(name: str) -> str | None:
    """The canonical library name closest to a misspelt ``name``, or None."""
    materials, aliases = _raw_library()
    candidates = list(materials) + list(aliases)
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.6)
    if not close:
        lowered = {c.lower(): c for c in candidates}
        if name.lower() in lowered:
            close = [lowered[name.lower()]]
    return resolve_name(close[0]) if close else None


def get_material(name: str) -> dict:
    """The library material ``name`` (canonical or alias) as a deck-form dict (a copy).

    Raises KeyError naming the known materials when ``name`` is not in the library.
    """
    canonical = resolve_name(name)
    if canonical is None:
        hint = suggest(name)
        did_you_mean = f" (did you mean {hint!r}?)" if hint else ""
        raise KeyError(
            f"unknown material {name!r}{did_you_mean}; known: {', '.join(known_names())}"
        )
    return copy.deepcopy(_raw_library()[0][canonical])


def failure_constants(name: str, model: str) -> dict | None:
    """The library's sourced constants of failure ``model`` for material ``name`` (canonical
    or alias): ``{"D1": .., ..., "status": "seen"|"unverified", "sources": {"D1": ..}}``
    (a copy), or None when the library has none."""
    _raw_library()
    canonical = resolve_name(name)
    found = _FAILURE_CONSTANTS.get(canonical, {}).get(model)
    return copy.deepcopy(found) if found is not None else None


def aliases_of(name: str) -> list[str]:
    """The aliases of the library material ``name`` (canonical or alias)."""
    canonical = resolve_name(name)
    return [a for a, c in _raw_library()[1].items() if c == canonical]


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _source_for(sources: dict, section: str | None, key: str) -> str:
    """Most specific source entry: 'strength.melt_temperature', then 'strength', then key."""
    if section is not None:
        for k in (f"{section}.{key}", section):
            if k in sources:
                return sources[k]
        return ""
    return sources.get(key, "")


def _summary_line(name: str, mat: dict) -> str:
    eos = mat["eos"]["type"]
    strength = mat.get("strength", {"type": "none"})["type"]
    model = eos if strength == "none" else f"{eos} + {strength}"
    aliases = aliases_of(name)
    alias_text = f"  (also: {', '.join(aliases)})" if aliases else ""
    return f"  {name:<14} {mat['density']:>9.6g} kg/m^3  {model:<30}{alias_text}".rstrip()


def describe(name: str | None = None) -> str:
    """Text for ``impactsph materials [NAME]``.

    Without a name: one line per library material (name, density, EOS + strength,
    aliases). With a name (canonical or alias): every parameter with its unit and its
    source. Raises KeyError for an unknown name.
    """
    if name is None:
        lines = [
            f"{len(known_names())} materials in the library (impactsph materials NAME for details):"
        ]
        lines += [_summary_line(n, m) for n, m in _raw_library()[0].items()]
        return "\n".join(lines)

    mat = get_material(name)
    canonical = resolve_name(name)
    sources = mat.get("sources", {})
    if isinstance(sources, str):
        sources = {"density": sources, "eos": sources, "strength": sources}
    title = canonical if canonical == name else f"{canonical} (alias {name})"
    aliases = aliases_of(canonical)
    lines = [title + (f"  [also: {', '.join(aliases)}]" if aliases else "")]
    if mat.get("source"):
        lines.append(f"  {mat['source']}")

    def row(indent: str, key: str, value, src: str) -> str:
        unit = UNITS.get(key, "")
        unit = "" if unit == "-" else unit
        return f"{indent}{key:<22} {_fmt(value):>12} {unit:<9} {src}".rstrip()

    for key in ("density", "specific_heat"):
        if key in mat:
            lines.append(row("  ", key, mat[key], _source_for(sources, None, key)))
    for section in ("eos", "strength"):
        table = mat.get(section, {"type": "none"})
        lines.append(f"  {section}: {table['type']}")
        for key, value in table.items():
            if key != "type":
                lines.append(row("    ", key, value, _source_for(sources, section, key)))
    jc = failure_constants(canonical, "johnson_cook")
    if jc is not None:
        lines.append(f"  johnson_cook_failure ({jc['status']}; used with base = {canonical!r} and "
                     "failure = {type = \"johnson_cook\"}):")
        for key in ("D1", "D2", "D3", "D4", "D5"):
            lines.append(row("    ", key, jc[key], jc.get("sources", {}).get(key, "")))
    for key, value in sources.items():
        if key not in ("density", "specific_heat", "eos", "strength") and "." not in key:
            lines.append(f"  {key}: {value}")
    return "\n".join(lines)
