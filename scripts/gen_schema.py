#!/usr/bin/env python
"""Write ``schemas/schema.usda`` from :class:`dentfair_usd.core.DentFairOptions`.

One attribute ``dentfair:<camelCase>`` per field except ``method``: type from the field's
annotation, fallback = the dataclass default, doc = the field's entry in the class docstring,
``allowedTokens`` for the string options with a tuple of choices (``MODES``, ...). Run
through ``scripts/gen_schema.sh``, which then runs usdGenSchema to produce
``generatedSchema.usda`` and ``plugInfo.json``.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dentfair_usd.cli import option_choices, option_docs  # noqa: E402
from dentfair_usd.core.options import DentFairOptions, usd_attribute_name  # noqa: E402

USD_TYPES = {"str": "token", "float": "double", "int": "int"}  # double: exact defaults

HEADER = '''#usda 1.0
(
    """DentFair USD schema: the per-asset set-up of dent removal (a codeless API schema).
    Written by scripts/gen_schema.py from DentFairOptions; do not edit by hand."""
    subLayers = [
        @usd/schema.usda@
    ]
)

over "GLOBAL" (
    customData = {
        string libraryName = "dentFair"
        string libraryPath = "."
        string libraryPrefix = "DentFair"
        bool skipCodeGeneration = true
    }
)
{
}

class "DentFairAPI" (
    inherits = </APISchemaBase>
    doc = """Dent removal set-up for a UsdGeom.Mesh, done once per asset.

    The painted envelope lives in the primvar primvars:dentfair:envelope (float[], vertex
    interpolation, values in [0, 1]); these attributes hold the mode, strength and the
    algorithm's knobs. Command-line flags of dentfair override them. The attributes mirror
    the fields of dentfair_usd.core.DentFairOptions (except method), fallbacks equal to its
    defaults."""
    customData = {
        token apiSchemaType = "singleApply"
    }
)
{
'''


def _literal(value: object) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def schema_source() -> str:
    docs = option_docs()
    choices = option_choices()
    defaults = DentFairOptions()
    lines = [HEADER]
    for f in dataclasses.fields(DentFairOptions):
        if f.name == "method":
            continue
        meta = []
        if f.name in choices:
            meta.append("allowedTokens = [" + ", ".join(f'"{m}"' for m in choices[f.name]) + "]")
        doc = docs.get(f.name, "").replace("``", "").replace('"', "'")
        meta.append(f'doc = "{doc}"')
        body = "\n".join(f"        {m}" for m in meta)
        lines.append(f"    uniform {USD_TYPES[str(f.type)]} {usd_attribute_name(f.name)} = "
                     f"{_literal(getattr(defaults, f.name))} (\n{body}\n    )\n")
    lines.append("}\n")
    return "".join(lines)


if __name__ == "__main__":
    out = ROOT / "schemas" / "schema.usda"
    out.write_text(schema_source())
    print(f"wrote {out}")
