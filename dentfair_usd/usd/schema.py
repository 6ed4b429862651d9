"""The codeless ``DentFairAPI`` schema: locating and registering its plug-in, and reading or
authoring its ``dentfair:`` attributes on a prim.

The attributes mirror the fields of :class:`~dentfair_usd.core.DentFairOptions` except
``method`` (a per-run choice, not asset set-up); ``tests/usd/test_schema.py`` keeps them in step.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from pxr import Plug, Sdf, Usd

from ..core.options import DentFairOptions, usd_attribute_name

__all__ = [
    "SCHEMA_NAME",
    "ENVELOPE_PRIMVAR",
    "SCHEMA_FIELDS",
    "schema_folder",
    "register_schema",
    "has_api",
    "apply_api",
    "read_schema_settings",
    "author_schema_settings",
]

SCHEMA_NAME = "DentFairAPI"
ENVELOPE_PRIMVAR = "dentfair:envelope"  # primvars:dentfair:envelope
SCHEMA_FIELDS: tuple[dataclasses.Field, ...] = tuple(
    f for f in dataclasses.fields(DentFairOptions) if f.name != "method"
)
_PY_TYPES = {"str": str, "float": float, "int": int}
_USD_TYPES = {
    "str": Sdf.ValueTypeNames.Token,
    "float": Sdf.ValueTypeNames.Double,  # double, so fallbacks equal the defaults exactly
    "int": Sdf.ValueTypeNames.Int,
}


def schema_folder() -> Path:
    """The folder holding ``plugInfo.json``: ``dentfair_usd/schemas`` in a wheel, else the
    repository's top-level ``schemas/`` (editable install or a source checkout)."""
    pkg = Path(__file__).resolve().parent.parent
    for cand in (pkg / "schemas", pkg.parent / "schemas"):
        if (cand / "plugInfo.json").is_file():
            return cand
    raise RuntimeError(
        f"DentFairAPI schema not found in {pkg / 'schemas'} or {pkg.parent / 'schemas'}"
    )


def register_schema() -> None:
    """Register the schema plug-in (idempotent).

    Must run before the first stage is opened or the schema registry is first used in this
    process: the registry is built once, and a later registration is ignored silently.
    """
    Plug.Registry().RegisterPlugins(str(schema_folder()))
    if Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(SCHEMA_NAME) is None:
        raise RuntimeError(
            f"{SCHEMA_NAME} is not in the USD schema registry: import dentfair_usd.usd before "
            "any stage is opened (the registry ignores plug-ins registered after first use)"
        )


def has_api(prim: Usd.Prim) -> bool:
    return prim.HasAPI(SCHEMA_NAME)


def apply_api(prim: Usd.Prim) -> None:
    """Apply ``DentFairAPI`` at the stage's current edit target."""
    if not prim.ApplyAPI(SCHEMA_NAME):
        raise RuntimeError(f"could not apply {SCHEMA_NAME} to {prim.GetPath()}")


def read_schema_settings(prim: Usd.Prim) -> dict[str, Any]:
    """The ``dentfair:`` attributes authored on ``prim``, as ``DentFairOptions`` keywords.

    Unauthored attributes are left out (their fallbacks equal the dataclass defaults).
    """
    out: dict[str, Any] = {}
    for f in SCHEMA_FIELDS:
        attr = prim.GetAttribute(usd_attribute_name(f.name))
        if attr and attr.HasAuthoredValue():
            value = attr.Get()
            if value is not None:
                out[f.name] = _PY_TYPES[str(f.type)](value)
    return out


def author_schema_settings(prim: Usd.Prim, settings: dict[str, Any]) -> None:
    """Author ``dentfair:`` attributes (uniform) at the current edit target."""
    by_name = {f.name: f for f in SCHEMA_FIELDS}
    for name, value in settings.items():
        f = by_name[name]
        attr = prim.CreateAttribute(
            usd_attribute_name(name), _USD_TYPES[str(f.type)], False, Sdf.VariabilityUniform
        )
        attr.Set(_PY_TYPES[str(f.type)](value))
