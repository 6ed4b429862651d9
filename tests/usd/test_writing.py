import os

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from dentfair_usd.usd import DentFairInputError
from dentfair_usd.usd.reading import open_stage
from dentfair_usd.usd.writing import (
    OverrideWriter,
    check_output_path,
    copy_override_layers,
    write_composed_stage,
)

PRIM = "/World/Geo/Body"


def _write(stage_path, out, frames=(1001.0, 1002.0), flush_bytes=64 << 20, default=False):
    stage = open_stage(stage_path)
    rng = np.random.default_rng(0)
    values = {}
    with OverrideWriter(str(out), stage.GetRootLayer(), [PRIM], flush_bytes) as w:
        for t in ([None] if default else frames):
            values[t] = rng.random((289, 3)).astype(np.float32)
            w.set_points(PRIM, t, values[t])
        w.commit({"dentfair": {"version": "x", "frames": [1.0, 2.0]}})
    return values


def _specs(layer):
    out = []
    layer.Traverse(Sdf.Path.absoluteRootPath, out.append)
    return [p for p in out if p != Sdf.Path.absoluteRootPath]


@pytest.mark.parametrize("ext", [".usdc", ".usda"])
def test_override_is_pure(stage_path, tmp_path, ext):
    out = tmp_path / f"fix{ext}"
    values = _write(stage_path, out)
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert layer.GetFileFormat().primaryFileExtension == ext[1:]
    paths = _specs(layer)
    assert sorted(map(str, paths)) == ["/World", "/World/Geo", PRIM, PRIM + ".points"]
    for p in paths:
        if p.IsPrimPath():
            spec = layer.GetPrimAtPath(p)
            assert spec.specifier == Sdf.SpecifierOver and not spec.typeName
            assert list(spec.properties.keys()) == (["points"] if str(p) == PRIM else [])
    attr = layer.GetAttributeAtPath(PRIM + ".points")
    assert attr.typeName == Sdf.ValueTypeNames.Point3fArray
    assert not attr.HasDefaultValue()
    assert layer.ListTimeSamplesForPath(attr.path) == [1001.0, 1002.0]
    np.testing.assert_array_equal(np.asarray(layer.QueryTimeSample(attr.path, 1002.0)),
                                  values[1002.0])
    # layer metadata copied from the input's root layer, and the tool's record
    assert (layer.startTimeCode, layer.endTimeCode) == (1001.0, 1004.0)
    assert layer.timeCodesPerSecond == 24 and layer.framesPerSecond == 24
    assert layer.customLayerData["dentfair"]["version"] == "x"
    assert [f for f in os.listdir(tmp_path) if f.startswith(".")] == []  # no temp file left


def test_default_value_mesh(stage_path, tmp_path):
    out = tmp_path / "fix.usda"
    values = _write(stage_path, out, default=True)
    layer = Sdf.Layer.FindOrOpen(str(out))
    attr = layer.GetAttributeAtPath(PRIM + ".points")
    np.testing.assert_array_equal(np.asarray(attr.default), values[None])
    assert layer.ListTimeSamplesForPath(attr.path) == []


def test_flushing_keeps_every_sample(stage_path, tmp_path):
    """Saving every ~2 frames (tiny flush size) must not lose or alter samples."""
    out = tmp_path / "fix.usdc"
    frames = [1001.0 + i for i in range(7)]
    values = _write(stage_path, out, frames=frames, flush_bytes=7000)
    layer = Sdf.Layer.FindOrOpen(str(out))
    ap = Sdf.Path(PRIM + ".points")
    assert layer.ListTimeSamplesForPath(ap) == frames
    for t in frames:
        np.testing.assert_array_equal(np.asarray(layer.QueryTimeSample(ap, t)), values[t])


def test_failure_leaves_nothing(stage_path, tmp_path):
    out = tmp_path / "fix.usdc"
    stage = open_stage(stage_path)
    with pytest.raises(RuntimeError):
        with OverrideWriter(str(out), stage.GetRootLayer(), [PRIM], flush_bytes=1) as w:
            w.set_points(PRIM, 1001.0, np.zeros((289, 3), np.float32))
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == ["shot.usda"]


@pytest.mark.parametrize("error", [KeyboardInterrupt, DentFairInputError])
def test_an_interrupted_start_leaves_nothing(stage_path, tmp_path, monkeypatch, error):
    """An interruption (a farm's SIGTERM arrives as a BaseException) or an error while the
    writer sets up its layer, before any context manager holds it: no temporary file and no
    folder it made are left."""
    import dentfair_usd.usd.writing as writing

    def fail(src, dst):
        assert any(name.endswith(".tmp.usdc") for name in os.listdir(tmp_path / "new" / "sub"))
        raise error("stop")

    monkeypatch.setattr(writing, "copy_layer_time_metadata", fail)
    stage = open_stage(stage_path)
    with pytest.raises(error):
        OverrideWriter(str(tmp_path / "new" / "sub" / "fix.usdc"), stage.GetRootLayer(), [PRIM])
    assert os.listdir(tmp_path) == ["shot.usda"]


def test_check_output_path(stage_path, tmp_path):
    with pytest.raises(DentFairInputError, match="is the input"):
        check_output_path(str(stage_path), inputs=[str(stage_path)])
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(DentFairInputError, match="is a file"):
        check_output_path(str(blocker / "sub" / "out.usdc"))
    with pytest.raises(DentFairInputError, match="must end in"):
        check_output_path(str(tmp_path / "out.abc"))
    assert check_output_path(str(tmp_path / "new" / "out.usdc")).endswith("out.usdc")


def test_composed_stage(stage_path, tmp_path):
    out = tmp_path / "out" / "fix.usdc"
    values = _write(stage_path, out)
    stage = open_stage(stage_path)
    comp = tmp_path / "out" / "composed.usda"
    write_composed_stage(str(comp), str(out), stage)
    layer = Sdf.Layer.FindOrOpen(str(comp))
    assert list(layer.subLayerPaths) == ["./fix.usdc", "../shot.usda"]
    assert layer.defaultPrim == "World"
    assert layer.pseudoRoot.GetInfo("upAxis") == "Z"
    assert layer.pseudoRoot.GetInfo("metersPerUnit") == 0.01
    assert (layer.startTimeCode, layer.endTimeCode, layer.timeCodesPerSecond) == (1001, 1004, 24)
    composed = Usd.Stage.Open(str(comp))
    pts = UsdGeom.Mesh(composed.GetPrimAtPath(PRIM)).GetPointsAttr()
    np.testing.assert_array_equal(np.asarray(pts.Get(1001.0)), values[1001.0])
    # frames the override does not hold come from the input (held, not interpolated, past 1002)
    assert composed.GetPrimAtPath(PRIM).HasAPI("DentFairAPI")


def test_copy_override_layers_joins_chunks(stage_path, tmp_path):
    a = _write(stage_path, tmp_path / "a.usdc", frames=(1001.0, 1002.0))
    b = _write(stage_path, tmp_path / "b.usda", frames=(1003.0,))
    out = copy_override_layers([str(tmp_path / "a.usdc"), str(tmp_path / "b.usda")],
                               str(tmp_path / "all.usdc"), flush_bytes=5000)
    layer = Sdf.Layer.FindOrOpen(out)
    ap = Sdf.Path(PRIM + ".points")
    assert layer.ListTimeSamplesForPath(ap) == [1001.0, 1002.0, 1003.0]
    np.testing.assert_array_equal(np.asarray(layer.QueryTimeSample(ap, 1003.0)), b[1003.0])
    np.testing.assert_array_equal(np.asarray(layer.QueryTimeSample(ap, 1001.0)), a[1001.0])
    with pytest.raises(DentFairInputError, match="overlap"):
        copy_override_layers([str(tmp_path / "a.usdc"), str(tmp_path / "a.usdc")],
                             str(tmp_path / "bad.usdc"))
    assert not (tmp_path / "bad.usdc").exists()
