"""The composed stage validates like the input: no UsdValidation error the input lacks."""

import pytest
from pxr import Usd, UsdValidation
from stages import write_mesh_stage

from dentfair_usd.runner import FixRequest, run_fix


def _errors(path):
    """Errors as (validator error name, prim paths): messages name the root layer, which
    differs between the input and the composed stage."""
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    stage = Usd.Stage.Open(str(path))
    out = set()
    for e in ctx.Validate(stage):
        if e.GetType() == UsdValidation.ValidationErrorType.Error:
            sites = tuple(sorted(str(s.GetPrim().GetPath()) for s in e.GetSites() if s.IsPrim()))
            out.add((e.GetName(), sites))
    return out


@pytest.mark.parametrize("normals", [None, "vertex", "faceVarying"])
def test_composed_stage_adds_no_validation_error(tmp_path, normals):
    stage_path = write_mesh_stage(tmp_path / "shot.usda", normals=normals)
    comp = tmp_path / "out" / "composed.usda"
    run_fix(FixRequest(input=str(stage_path), output=str(tmp_path / "out" / "fix.usdc"),
                       composed=str(comp), overrides={"method": "laplacian"}))
    assert _errors(comp) - _errors(stage_path) == set()


def test_the_check_has_teeth(tmp_path):
    """A hand-made composed stage without metadata and with a mistyped points override is
    flagged: the comparison above would catch such a writer."""
    write_mesh_stage(tmp_path / "s.usda")
    (tmp_path / "bad.usda").write_text(
        '#usda 1.0\n(\n    subLayers = [@./s.usda@]\n)\n'
        'over "World" {\n over "Geo" {\n  over "Body" {\n   float3[] points = [(0,0,0)]\n'
        '  }\n }\n}\n')
    names = {n for n, _ in _errors(tmp_path / "bad.usda") - _errors(tmp_path / "s.usda")}
    assert {"AttributeTypeMismatch", "MissingUpAxisMetadata", "MissingDefaultPrim"} <= names
