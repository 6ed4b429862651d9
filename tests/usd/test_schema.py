import dataclasses
import subprocess
import sys
from pathlib import Path

from pxr import Sdf, Usd

import dentfair_usd.usd  # noqa: F401
from dentfair_usd.cli import option_choices
from dentfair_usd.core.options import DentFairOptions, usd_attribute_name
from dentfair_usd.usd.schema import (
    SCHEMA_NAME,
    apply_api,
    author_schema_settings,
    read_schema_settings,
    schema_folder,
)

ROOT = Path(__file__).resolve().parents[2]
SCALAR = {"str": Sdf.ValueTypeNames.Token, "float": Sdf.ValueTypeNames.Double,
          "int": Sdf.ValueTypeNames.Int}


def _definition():
    d = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(SCHEMA_NAME)
    assert d is not None, "DentFairAPI is not registered"
    return d


def test_schema_attributes_mirror_options():
    d = _definition()
    fields = [f for f in dataclasses.fields(DentFairOptions) if f.name != "method"]
    assert set(d.GetPropertyNames()) == {usd_attribute_name(f.name) for f in fields}
    defaults = DentFairOptions()
    for f in fields:
        name = usd_attribute_name(f.name)
        attr = d.GetAttributeDefinition(name)
        assert attr.GetTypeName() == SCALAR[str(f.type)], name
        assert attr.GetVariability() == Sdf.VariabilityUniform, name
        fallback = d.GetAttributeFallbackValue(name)
        assert fallback == getattr(defaults, f.name), (name, fallback)
    assert list(d.GetAttributeDefinition("dentfair:mode").GetMetadata("allowedTokens")) == [
        "dent", "wrinkle", "both"]
    for name, choices in option_choices().items():
        if name != "method":
            tokens = d.GetAttributeDefinition(usd_attribute_name(name)).GetMetadata("allowedTokens")
            assert list(tokens) == list(choices), name


def test_schema_folder_holds_the_plugin():
    folder = schema_folder()
    assert (folder / "plugInfo.json").is_file()
    assert (folder / "generatedSchema.usda").is_file()


def test_generated_files_are_up_to_date(tmp_path):
    """schema.usda matches DentFairOptions, and usdGenSchema would not change its output."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from gen_schema import schema_source

    assert (ROOT / "schemas" / "schema.usda").read_text() == schema_source(), \
        "run scripts/gen_schema.sh"
    for name in ("schema.usda", "generatedSchema.usda", "plugInfo.json"):
        (tmp_path / name).write_bytes((ROOT / "schemas" / name).read_bytes())
    res = subprocess.run([sys.executable, "-m", "pxr.Usd.usdGenSchema", "--quiet", "--validate",
                          "schema.usda", "."], cwd=tmp_path, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_registered_in_a_fresh_process():
    """Importing the adapter registers the schema before any stage opens."""
    code = ("import dentfair_usd.usd; from pxr import Usd; "
            "s = Usd.Stage.CreateInMemory(); p = s.DefinePrim('/M', 'Mesh'); "
            "p.ApplyAPI('DentFairAPI'); print(p.HasAPI('DentFairAPI'), "
            "p.GetAttribute('dentfair:strength').Get())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.split()
    assert out == ["True", "1.0"]


def test_settings_round_trip():
    stage = Usd.Stage.CreateInMemory()
    prim = stage.DefinePrim("/M", "Mesh")
    apply_api(prim)
    assert prim.HasAPI(SCHEMA_NAME)
    assert read_schema_settings(prim) == {}  # fallbacks only: nothing authored
    an_int = next(f.name for f in dataclasses.fields(DentFairOptions) if str(f.type) == "int")
    settings = {"mode": "wrinkle", "strength": 0.5, an_int: 7}
    author_schema_settings(prim, settings)
    assert read_schema_settings(prim) == settings
