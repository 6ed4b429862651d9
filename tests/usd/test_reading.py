import numpy as np
import pytest
from pxr import Usd, UsdGeom
from stages import dented_sheet, write_mesh_stage

from dentfair_usd.usd import DentFairInputError
from dentfair_usd.usd.reading import (
    FrameReader,
    composition_errors,
    context_samples,
    layer_files,
    open_stage,
    plan_meshes,
    read_envelope,
    read_points,
    select_meshes,
)

PRIM = "/World/Geo/Body"


def test_plan_reads_frames_topology_and_settings(tmp_path):
    path = write_mesh_stage(tmp_path / "s.usda", settings={"strength": 0.5, "mode": "both"})
    (plan,) = plan_meshes(open_stage(path))
    assert plan.path == PRIM
    assert plan.times == (1001.0, 1002.0, 1003.0, 1004.0)
    assert plan.n_points == 17 * 17 and plan.n_faces == 16 * 16
    assert plan.options.strength == 0.5 and plan.options.mode == "both"
    assert not plan.left_handed and not plan.envelope_varies
    # Command-line values win over the schema's.
    (plan,) = plan_meshes(open_stage(path), overrides={"strength": 0.25, "order": None})
    assert plan.options.strength == 0.25 and plan.options.mode == "both"
    assert plan.settings_source == {"strength": "cli", "mode": "schema"}


def test_points_are_a_float32_view(stage_path):
    stage = open_stage(stage_path)
    prim = stage.GetPrimAtPath(PRIM)
    pts = read_points(prim, 1002.0)
    dented = dented_sheet()[0]
    assert pts.dtype == np.float32 and pts.shape == (289, 3)
    np.testing.assert_array_equal(pts, dented[1].astype(np.float32))


@pytest.mark.parametrize("kind", ["indexed", "sampled"])
def test_envelope_indexed_or_time_sampled(tmp_path, kind):
    path = write_mesh_stage(tmp_path / "s.usda", envelope=kind)
    stage = open_stage(path)
    (plan,) = plan_meshes(stage)
    env = dented_sheet()[3]
    got = read_envelope(stage.GetPrimAtPath(PRIM), 1003.0, plan.n_points, str(path))
    want = env if kind == "indexed" else env * np.float32(1.0 - 0.2)
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert plan.envelope_varies == (kind == "sampled")
    reader = FrameReader(str(path))
    _, e1 = reader.read(plan, 1001.0)
    _, e4 = reader.read(plan, 1004.0)
    assert (e1 != e4).any() == (kind == "sampled")


def test_static_mesh_is_planned_at_default_time(tmp_path):
    path = write_mesh_stage(tmp_path / "s.usda", static=True)
    (plan,) = plan_meshes(open_stage(path))
    assert plan.times == (None,)
    with pytest.raises(DentFairInputError, match="no time samples"):
        plan_meshes(open_stage(path), frames=[1001.0])


def test_left_handed_orientation(tmp_path):
    path = write_mesh_stage(tmp_path / "s.usda", left_handed=True)
    (plan,) = plan_meshes(open_stage(path))
    assert plan.left_handed


def test_frames_intersect_authored_samples(stage_path):
    (plan,) = plan_meshes(open_stage(stage_path), frames=[1000.0, 1002.0, 1004.0, 1010.0])
    assert plan.times == (1002.0, 1004.0)
    assert plan.coverage_note.startswith("2 of the 4 authored samples (from 1001 to 1003)")
    assert plan_meshes(open_stage(stage_path))[0].coverage_note == ""


def test_a_whole_frame_takes_its_sub_frame_samples(tmp_path):
    """A motion-blurred cache: ``--frames 1002`` is the frame's samples from 1001.5 up to
    1002.5 (``frames.samples_for_frames``), not the sample at 1002 alone."""
    path = write_mesh_stage(tmp_path / "s.usda")
    stage = open_stage(path)
    attr = stage.GetPrimAtPath("/World/Geo/Body").GetAttribute("points")
    for t in (1001.5, 1001.75, 1002.25, 1002.5):
        attr.Set(attr.Get(1002.0), t)
    (plan,) = plan_meshes(stage, frames=[1002.0])
    assert plan.times == (1001.5, 1001.75, 1002.0, 1002.25)
    (plan,) = plan_meshes(stage, frames=[1002.25])
    assert plan.times == (1002.25,)


def test_reads_through_composition(tmp_path):
    """Topology, envelope and API in a referenced asset; points samples in a sublayer."""
    asset = write_mesh_stage(tmp_path / "asset.usda", prim="/Asset/Body")
    cache = Usd.Stage.CreateNew(str(tmp_path / "cache.usda"))
    asset_stage = Usd.Stage.Open(str(asset))
    src = asset_stage.GetPrimAtPath("/Asset/Body")
    over = cache.OverridePrim("/Shot/Char/Body")
    attr = over.CreateAttribute("points", src.GetAttribute("points").GetTypeName())
    for t in (1001.0, 1002.0):
        attr.Set(np.asarray(src.GetAttribute("points").Get(t)) + 1.0, t)
    cache.GetRootLayer().Save()
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    shot.GetRootLayer().subLayerPaths.append("./cache.usda")
    UsdGeom.Xform.Define(shot, "/Shot")
    shot.DefinePrim("/Shot/Char").GetReferences().AddReference("./asset.usda", "/Asset")
    shot.GetRootLayer().Save()
    (plan,) = plan_meshes(open_stage(tmp_path / "shot.usda"))
    assert plan.path == "/Shot/Char/Body"
    # the sublayer's samples are stronger than the asset's: only its two frames are authored
    assert plan.times == (1001.0, 1002.0)


def test_a_stage_that_does_not_compose_completely_is_an_input_error(tmp_path):
    """A missing sublayer or referenced asset over the mesh is an error naming it (the points
    would come from what is left); a missing asset elsewhere on the stage is not."""
    write_mesh_stage(tmp_path / "asset.usda", prim="/Asset/Body")
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    shot.GetRootLayer().subLayerPaths.append("./cache.usda")  # never written
    UsdGeom.Xform.Define(shot, "/Shot")
    shot.DefinePrim("/Shot/Char").GetReferences().AddReference("./asset.usda", "/Asset")
    shot.DefinePrim("/Shot/Prop").GetReferences().AddReference("./prop.usda")  # missing
    shot.GetRootLayer().Save()
    stage = open_stage(tmp_path / "shot.usda")
    assert len(composition_errors(stage)) == 2
    assert len(composition_errors(stage, "/Shot/Prop")) == 2  # its own and the sublayer's
    with pytest.raises(DentFairInputError, match="does not compose completely") as e:
        plan_meshes(stage)
    assert "cache.usda" in str(e.value) and "/Shot/Char/Body" in str(e.value)
    # without the sublayer, the prop's missing asset does not touch the mesh
    shot.GetRootLayer().subLayerPaths.clear()
    (plan,) = plan_meshes(shot)
    assert plan.path == "/Shot/Char/Body"
    # a missing asset that held the mesh: named, instead of "no mesh on the stage"
    shot.GetPrimAtPath("/Shot/Char").GetReferences().ClearReferences()
    shot.GetPrimAtPath("/Shot/Char").GetReferences().AddReference("./gone.usda", "/Asset")
    with pytest.raises(DentFairInputError, match="gone.usda"):
        plan_meshes(shot)
    with pytest.raises(DentFairInputError, match="gone.usda"):
        select_meshes(shot, ["/Shot/Char/Body"])


def test_a_mesh_inside_an_instance_is_an_input_error(tmp_path):
    """Overrides on an instance proxy have no effect: named or found, it is refused."""
    write_mesh_stage(tmp_path / "asset.usda", prim="/Asset/Body")
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    char = shot.DefinePrim("/Shot/Char")
    char.GetReferences().AddReference("./asset.usda", "/Asset")
    char.SetInstanceable(True)
    for named in ([], ["/Shot/Char/Body"]):
        with pytest.raises(DentFairInputError, match="inside the instance /Shot/Char") as e:
            select_meshes(shot, named)
        assert "/Shot/Char/Body" in str(e.value)
    char.SetInstanceable(False)
    assert [str(p.GetPath()) for p in select_meshes(shot)] == ["/Shot/Char/Body"]


def test_plan_normals_decides_what_becomes_of_authored_normals(tmp_path):
    """primvars:normals wins over normals; indexed, constant or miscounted normals are kept
    (and said); none authored: nothing to say."""
    from pxr import Sdf, Vt

    def plan(**kw):
        src = write_mesh_stage(tmp_path / f"s{len(list(tmp_path.iterdir()))}.usda", **kw)
        stage = open_stage(src)
        return stage, plan_meshes(stage)[0]

    _, p = plan()
    assert (p.normals, p.normals_note) == (None, "")
    _, p = plan(normals="vertex")
    assert (p.normals, p.normals_interpolation) == ("normals", "vertex")
    _, p = plan(normals="indexed")
    assert p.normals is None and "indexed" in p.normals_note
    stage, p = plan(normals="faceVarying")
    assert (p.normals, p.normals_interpolation) == ("primvars:normals", "faceVarying")
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(PRIM))
    mesh.GetNormalsAttr().Set(Vt.Vec3fArray([(0, 0, 1)] * p.n_points))  # weaker than the primvar
    assert plan_meshes(stage)[0].normals == "primvars:normals"
    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    pv.SetInterpolation(UsdGeom.Tokens.constant)
    q = plan_meshes(stage)[0]
    assert q.normals is None and "constant interpolation" in q.normals_note
    pv.SetInterpolation(UsdGeom.Tokens.vertex)  # faceVarying counts under vertex
    q = plan_meshes(stage)[0]
    assert q.normals is None and f"values for {p.n_points}" in q.normals_note
    q = plan_meshes(stage, carry_normals=False)[0]
    assert q.normals is None and "--normals keep" in q.normals_note
    assert Sdf.ValueTypeNames.Normal3fArray == pv.GetTypeName()


def test_select_errors(stage_path, tmp_path):
    stage = open_stage(stage_path)
    with pytest.raises(DentFairInputError, match="no such prim") as e:
        select_meshes(stage, ["/World/Nope"])
    assert str(stage_path) in str(e.value) and "/World/Nope" in str(e.value)
    with pytest.raises(DentFairInputError, match="not a UsdGeom.Mesh"):
        select_meshes(stage, ["/World"])
    no_api = write_mesh_stage(tmp_path / "noapi.usda", api=False)
    with pytest.raises(DentFairInputError, match="no UsdGeom.Mesh with DentFairAPI"):
        select_meshes(open_stage(no_api))
    assert select_meshes(open_stage(no_api), [PRIM])  # --prim works without the API
    # Named twice (a farm script's list), fixed once: the layer had failed to author it twice.
    assert [str(p.GetPath()) for p in select_meshes(stage, [PRIM, PRIM])] == [PRIM]


def test_error_names_file_prim_and_frame(tmp_path):
    path = write_mesh_stage(tmp_path / "s.usda", topology_change=True)
    with pytest.raises(DentFairInputError) as e:
        plan_meshes(open_stage(path))
    msg = str(e.value)
    assert str(path) in msg and PRIM in msg and "frame 1003" in msg and "topology" in msg


def test_context_samples_are_the_window_around_the_processed_frames():
    samples = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0]
    assert context_samples(samples, [3.0, 4.0], 1) == (2.0, 5.0)
    # Within k of the shot's first sample the window is its first 2 k + 1 samples.
    assert context_samples(samples, [1.0], 2) == (2.0, 3.0, 4.0, 5.0)
    assert context_samples(samples, [2.0], 2) == (1.0, 3.0, 4.0, 5.0)
    assert context_samples(samples, [8.0], 2) == (3.0, 4.0, 5.0, 6.0)  # and its last
    assert context_samples(samples, [1.0], 4) == (2.0, 3.0, 4.0, 5.0, 6.0, 8.0)  # a short shot
    assert context_samples(samples, [6.0], 1) == (5.0, 8.0)  # samples, not time codes
    assert context_samples(samples, [2.0, 5.0], 1) == (1.0, 3.0, 4.0, 6.0)
    assert context_samples(samples, [3.0], 0) == ()
    assert context_samples([], [None], 3) == ()
    # A sample that does not join (another topology) ends the window on its side.
    assert context_samples(samples, [3.0], 3, joins=lambda t: t != 5.0) == (1.0, 2.0, 4.0)
    # ... and counts as the shot's end: the window reaches 2 k back from it.
    assert context_samples(samples, [6.0], 1, joins=lambda t: t != 8.0) == (4.0, 5.0)


def test_plan_names_the_temporal_window_context_and_stops_it_at_a_topology_change(tmp_path):
    path = write_mesh_stage(tmp_path / "s.usda", frames=6)
    (plan,) = plan_meshes(open_stage(path), frames=[1003.0], overrides={"temporal_window": 2})
    assert plan.times == (1003.0,) and plan.context == (1001.0, 1002.0, 1004.0, 1005.0)
    # The half-widths the window reads for the context's fixes: the context's own context.
    assert plan.measure == (1006.0,)  # 1001 is the first sample; 1005's window reaches 1006
    (plan,) = plan_meshes(open_stage(path), frames=[1003.0], overrides={"temporal_window": 0})
    assert plan.context == () and plan.measure == ()
    (plan,) = plan_meshes(open_stage(path), frames=[1003.0],
                          overrides={"temporal_window": 2, "method": "taubin"})
    assert plan.measure == ()  # the baselines read no half-width
    # In the middle of a longer shot: the context's zones are averaged over 2 samples on each
    # side (zone_window(2)), each grown by the half-width read over 2 samples around it.
    path = write_mesh_stage(tmp_path / "long.usda", frames=20)
    (plan,) = plan_meshes(open_stage(path), frames=[1010.0], overrides={"temporal_window": 2})
    assert plan.context == (1008.0, 1009.0, 1011.0, 1012.0)
    assert plan.measure == (1004.0, 1005.0, 1006.0, 1007.0, 1013.0, 1014.0, 1015.0, 1016.0)
    # The topology changes at 1003 (and stays): the window of 1001-1002 ends before it.
    path = write_mesh_stage(tmp_path / "t.usda", topology_change=True)
    (plan,) = plan_meshes(open_stage(path), frames=[1001.0, 1002.0],
                          overrides={"temporal_window": 1})
    assert plan.context == ()
    (plan,) = plan_meshes(open_stage(path), frames=[1004.0], overrides={"temporal_window": 3})
    assert plan.context == (1003.0,)


def test_layer_files_are_every_file_the_stage_is_composed_of(tmp_path):
    """Root, sublayer and referenced asset (what no output may overwrite); not the session
    layer, which has no file."""
    asset = write_mesh_stage(tmp_path / "asset.usda", prim="/Asset/Body")
    (tmp_path / "cache.usda").write_text("#usda 1.0\n")
    (tmp_path / "shot.usda").write_text(
        '#usda 1.0\n(\n    subLayers = [@cache.usda@]\n)\n'
        'def "Char" (\n    references = @asset.usda@</Asset>\n)\n{\n}\n')
    files = layer_files(open_stage(tmp_path / "shot.usda"))
    assert files == sorted(str(tmp_path / n) for n in ("shot.usda", "cache.usda", asset.name))
