"""The command line end to end: results, purity, and every bad input -> exit 2, no output."""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).parent / "usd"))
from stages import write_mesh_stage  # noqa: E402

from dentfair_usd.cli import cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PRIM = "/World/Geo/Body"
FAST = ["--method", "laplacian", "--workers", "1"]


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def _sha(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def test_fix_matches_dentfairer_and_keeps_input(tmp_path):
    from pxr import Sdf, Usd, UsdGeom

    from dentfair_usd.core import DentFairer, DentFairOptions

    src = write_mesh_stage(tmp_path / "shot.usda", settings={"strength": 0.8})
    before = _sha(src)
    out, comp = tmp_path / "out" / "fix.usdc", tmp_path / "out" / "comp.usda"
    res = run("fix", src, "-o", out, "--stage", comp, "--frames", "1001-1004x1",
              "--baseline-iterations", "7", *FAST)
    assert res.exit_code == 0, res.output
    assert "Progress: 100%" in res.output and "Processed 4 frame(s)" in res.output
    assert _sha(src) == before  # the cache itself is never touched
    stage = Usd.Stage.Open(str(src))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(PRIM))
    env = np.asarray(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("dentfair:envelope").Get())
    opts = DentFairOptions(method="laplacian", strength=0.8, baseline_iterations=7)
    fairer = DentFairer(np.asarray(mesh.GetFaceVertexCountsAttr().Get()),
                        np.asarray(mesh.GetFaceVertexIndicesAttr().Get()), len(env), opts)
    composed = Usd.Stage.Open(str(comp))
    cpts = UsdGeom.Mesh(composed.GetPrimAtPath(PRIM)).GetPointsAttr()
    for t in (1001.0, 1004.0):
        want = fairer.fix(np.asarray(mesh.GetPointsAttr().Get(t)), env).points
        got = np.asarray(cpts.Get(t))
        np.testing.assert_allclose(got, want, atol=1e-6, rtol=0)
        assert np.abs(got - np.asarray(mesh.GetPointsAttr().Get(t))).max() > 1e-3
    layer = Sdf.Layer.FindOrOpen(str(out))
    record = layer.customLayerData["dentfair"]
    assert record["meshes"][PRIM]["settings"]["strength"] == 0.8
    assert record["meshes"][PRIM]["settings"]["baseline_iterations"] == 7
    assert record["frames"] == "1001-1004"


def test_progress_lines_and_subprocess(tmp_path):
    """A real process: ``python -m dentfair_usd``, piped stdout gives Progress lines."""
    src = write_mesh_stage(tmp_path / "shot.usda", frames=3)
    out = tmp_path / "fix.usda"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "dentfair_usd", "fix", str(src), "-o", str(out),
                           *FAST], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("Progress:")]
    assert lines == ["Progress: 33%", "Progress: 66%", "Progress: 100%"]
    assert out.is_file()
    bad = subprocess.run([sys.executable, "-m", "dentfair_usd", "fix", str(tmp_path / "nope.usda"),
                          "-o", str(tmp_path / "x.usdc")], capture_output=True, text=True,
                         env=env, timeout=120)
    assert bad.returncode == 2 and "does not exist" in bad.stderr


def test_sigterm_leaves_nothing(tmp_path):
    """A farm stops a job with SIGTERM: exit 143, and neither the temporary file nor the
    folder the run made is left."""
    import shutil
    import signal
    import time

    for item in ("neck.usda", "neck"):
        src = ROOT / "sample_stages" / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, tmp_path / item)
    before = sorted(p.name for p in tmp_path.iterdir())
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "dentfair_usd", "fix",
                             str(tmp_path / "neck.usda"), "-o", str(tmp_path / "out" / "f.usdc"),
                             "--workers", "1", "-q"], env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list((tmp_path / "out").glob(".f.usdc.*")) and time.monotonic() < deadline:
        time.sleep(0.02)  # until the writer has made its temporary file
    assert proc.poll() is None, "the run ended before it could be stopped"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "terminated" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def _blocked(tmp_path):
    blocker = tmp_path / "plain_file"
    blocker.write_text("not a folder")
    return blocker / "out" / "fix.usdc"


def _corrupt(path, name):
    """Break one value of the stage at ``path`` the way ``name`` says, in place."""
    from pxr import Usd, UsdGeom, Vt

    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(PRIM))
    if name == "nan_points":  # one point of one frame, mid-shot
        pts = np.array(mesh.GetPointsAttr().Get(1003.0))
        pts[5, 1] = np.nan
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts), 1003.0)
    elif name == "nan_envelope":
        pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("dentfair:envelope")
        env = np.array(pv.Get())
        env[10] = np.nan
        pv.Set(Vt.FloatArray.FromNumpy(env))
    elif name == "bad_frame_normals":  # authored normals, one frame short
        n = np.array(mesh.GetNormalsAttr().Get(1003.0))[:-3]
        mesh.GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(n), 1003.0)
    elif name == "negative_index":
        idx = np.array(mesh.GetFaceVertexIndicesAttr().Get())
        idx[3] = -1
        mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(idx))
    stage.GetRootLayer().Save()


def _case(tmp_path, name):
    """(input path, extra args, output path, words the message must contain)"""
    out = tmp_path / "out" / "fix.usdc"
    good = tmp_path / "shot.usda"
    if name not in ("missing", "not_usd"):
        kwargs = {"no_envelope": {"envelope": None}, "short_envelope": {"envelope": "short"},
                  "topology": {"topology_change": True},
                  "bad_frame_envelope": {"envelope": "sampled_bad"},
                  "bad_frame_normals": {"normals": "vertex"}}.get(name, {})
        write_mesh_stage(good, **kwargs)
        _corrupt(good, name)
    if name == "missing":
        return tmp_path / "nope.usda", [], out, ["nope.usda", "does not exist"]
    if name == "not_usd":
        bad = tmp_path / "junk.usda"
        bad.write_text("this is not a USD file\n")
        return bad, [], out, ["junk.usda", "not a readable USD file"]
    if name == "no_prim":
        return good, ["--prim", "/World/Missing"], out, ["shot.usda", "/World/Missing", "no such"]
    if name == "not_mesh":
        return good, ["--prim", "/World/Geo"], out, ["shot.usda", "/World/Geo",
                                                      "not a UsdGeom.Mesh"]
    if name == "no_envelope":
        return good, [], out, ["shot.usda", PRIM, "envelope"]
    if name == "short_envelope":
        return good, [], out, ["shot.usda", PRIM, "286 values", "289 points"]
    if name == "topology":
        return good, [], out, ["shot.usda", PRIM, "frame 1003", "topology"]
    if name == "bad_frame_envelope":
        return good, [], out, ["shot.usda", PRIM, "frame 1003", "288 values"]
    if name == "nan_points":
        return good, [], out, ["shot.usda", PRIM, "frame 1003", "NaN or inf", "point 5"]
    if name == "bad_frame_normals":
        return good, [], out, ["shot.usda", PRIM, "frame 1003", "normals has 286 values",
                               "--normals keep"]
    if name == "nan_envelope":
        return good, [], out, ["shot.usda", PRIM, "NaN or inf", "point 10"]
    if name == "negative_index":
        return good, [], out, ["shot.usda", PRIM, "negative index (-1)"]
    if name == "frames_syntax":
        return good, ["--frames", "10-x"], out, ["--frames", "10-x"]
    if name == "frames_none":
        return good, ["--frames", "1-10"], out, ["shot.usda", PRIM, "1-10", "no authored frame"]
    if name == "output_is_input":
        return good, [], good, ["shot.usda", "is the input"]
    if name == "output_is_sublayer":  # the cache under the shot: writing it would lose it
        shot = tmp_path / "over.usda"
        shot.write_text(f'#usda 1.0\n(\n    subLayers = [@{good.name}@]\n)\n')
        return shot, [], good, ["shot.usda", "a layer the input stage is composed of"]
    if name == "unwritable":
        return good, [], _blocked(tmp_path), ["plain_file", "is a file"]
    raise AssertionError(name)


@pytest.mark.parametrize("name", ["missing", "not_usd", "no_prim", "not_mesh", "no_envelope",
                                  "short_envelope", "topology", "bad_frame_envelope",
                                  "nan_points", "nan_envelope", "negative_index",
                                  "bad_frame_normals",
                                  "frames_syntax", "frames_none",
                                  "output_is_input", "output_is_sublayer", "unwritable"])
def test_bad_input_exits_2_and_leaves_nothing(tmp_path, name):
    src, extra, out, words = _case(tmp_path, name)
    before = {p: _sha(p) if p.is_file() else None for p in tmp_path.rglob("*")}
    res = run("fix", src, "-o", out, "--stage", tmp_path / "out" / "comp.usda", *extra, *FAST)
    assert res.exit_code == 2, res.output
    for w in words:
        assert w in res.output, (w, res.output)
    # No output file, no temp file, no folder, and every file as it was.
    assert {p: _sha(p) if p.is_file() else None for p in tmp_path.rglob("*")} == before


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_bad_frame_found_by_the_first_pass_exits_2_and_leaves_nothing(tmp_path, workers):
    """With dentfair's temporal window the first pass reads a frame before it is fixed: a
    point that is NaN there is reported as when the fix reads it, and nothing is written."""
    src, _, out, words = _case(tmp_path, "nan_points")
    before = {p: _sha(p) if p.is_file() else None for p in tmp_path.rglob("*")}
    res = run("fix", src, "-o", out, "--workers", workers)
    assert res.exit_code == 2, res.output
    for w in words:
        assert w in res.output, (w, res.output)
    assert {p: _sha(p) if p.is_file() else None for p in tmp_path.rglob("*")} == before


def test_internal_failure_exits_1(tmp_path, monkeypatch):
    import dentfair_usd.runner as runner

    src = write_mesh_stage(tmp_path / "shot.usda")

    def boom(*a, **k):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(runner, "process_frame", boom)
    res = run("fix", src, "-o", tmp_path / "fix.usdc", *FAST)
    assert res.exit_code == 1 and "internal error" in res.output
    assert sorted(os.listdir(tmp_path)) == ["shot.usda"]


def test_run_error_exits_1_with_its_message_and_no_traceback(tmp_path, monkeypatch):
    import dentfair_usd.runner as runner
    from dentfair_usd.errors import DentFairRunError

    src = write_mesh_stage(tmp_path / "shot.usda")

    def died(input_path, t, plans, *rest):
        raise DentFairRunError("a worker process stopped abruptly", file=input_path,
                               prim=plans[0].path, frame=t)

    monkeypatch.setattr(runner, "process_frame", died)
    res = run("fix", src, "-o", tmp_path / "fix.usdc", *FAST)
    assert res.exit_code == 1, res.output
    assert "shot.usda: prim /World/Geo/Body: frame 1001: a worker process stopped" in res.output
    assert "Traceback" not in res.output and "internal error" not in res.output
    assert sorted(os.listdir(tmp_path)) == ["shot.usda"]


def test_knob_flags_cover_every_option():
    import dataclasses

    from dentfair_usd.core.options import DentFairOptions

    help_text = run("fix", "--help").output
    for f in dataclasses.fields(DentFairOptions):
        assert "--" + f.name.replace("_", "-") in help_text
    res = run("fix", "x.usda", "-o", "y.usdc", "--strength", "2")
    assert res.exit_code == 2  # out-of-range value is a usage error


def test_bad_option_value_is_exit_2(tmp_path):
    src = write_mesh_stage(tmp_path / "shot.usda")
    res = run("fix", src, "-o", tmp_path / "fix.usdc", "--strength", "1.5", *FAST)
    assert res.exit_code == 2 and "strength" in res.output
    assert sorted(os.listdir(tmp_path)) == ["shot.usda"]


def test_setup_then_fix(tmp_path):
    from pxr import Sdf, Usd, UsdGeom

    src = write_mesh_stage(tmp_path / "raw.usda", api=False, envelope=None)
    layer = tmp_path / "setup.usda"
    res = run("setup", src, "--prim", PRIM, "-o", layer, "--sphere", "0", "0", "-0.15", "0.6",
              "--mode", "both", "--strength", "0.5")
    assert res.exit_code == 0, res.output
    spec_layer = Sdf.Layer.FindOrOpen(str(layer))
    spec = spec_layer.GetPrimAtPath(PRIM)
    assert spec.specifier == Sdf.SpecifierOver and not spec.typeName
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    shot.GetRootLayer().subLayerPaths = ["./setup.usda", "./raw.usda"]
    shot.GetRootLayer().Save()
    prim = shot.GetPrimAtPath(PRIM)
    assert prim.HasAPI("DentFairAPI")
    assert prim.GetAttribute("dentfair:mode").Get() == "both"
    env = np.asarray(UsdGeom.PrimvarsAPI(prim).GetPrimvar("dentfair:envelope").Get())
    assert env.max() == 1.0 and env.min() == 0.0 and 0 < (env > 0).mean() < 0.5
    res = run("inspect", tmp_path / "shot.usda")
    assert res.exit_code == 0 and "[DentFairAPI]" in res.output and "mode=both" in res.output
    res = run("fix", tmp_path / "shot.usda", "-o", tmp_path / "fix.usdc", *FAST)
    assert res.exit_code == 0, res.output
    # A set-up written over a layer the stage is made of would replace it.
    digest = _sha(src)
    res = run("setup", tmp_path / "shot.usda", "--prim", PRIM, "-o", src)
    assert res.exit_code == 2 and "a layer the input stage is composed of" in res.output
    assert _sha(src) == digest


@pytest.mark.parametrize("sphere, words", [
    (["0", "0", "0", "-1"], ["--sphere radius must be > 0"]),
    (["100", "100", "100", "0.1"], ["raw.usda", PRIM, "paints no point", "span [-1, -1,"]),
])
def test_setup_with_a_sphere_that_paints_nothing_is_exit_2(tmp_path, sphere, words):
    src = write_mesh_stage(tmp_path / "raw.usda", api=False, envelope=None)
    res = run("setup", src, "--prim", PRIM, "-o", tmp_path / "setup.usda", "--sphere", *sphere)
    assert res.exit_code == 2, res.output
    for w in words:
        assert w in res.output, (w, res.output)
    assert not (tmp_path / "setup.usda").exists()


def test_merge_chunks_equals_one_run(tmp_path):
    from pxr import Sdf

    src = write_mesh_stage(tmp_path / "shot.usda", frames=5)
    res = run("fix", src, "-o", tmp_path / "all.usdc", "--prim", PRIM, "--prim", PRIM, *FAST)
    assert res.exit_code == 0 and "note:" not in res.output, res.output
    res = run("fix", src, "-o", tmp_path / "a.usdc", "--frames", "1001-1002", *FAST)
    # A chunk says what it leaves out, and what USD shows there over the input alone.
    assert res.exit_code == 0
    assert "note: 3 of the 5 authored samples (from 1003 to 1005) are not in the layer" \
        in res.output and "merge it" in res.output
    assert run("fix", src, "-o", tmp_path / "b.usda", "--frames", "1003-1005", *FAST).exit_code == 0
    res = run("merge", tmp_path / "a.usdc", tmp_path / "b.usda", "-o", tmp_path / "m.usdc")
    assert res.exit_code == 0, res.output
    one, merged = Sdf.Layer.FindOrOpen(str(tmp_path / "all.usdc")), \
        Sdf.Layer.FindOrOpen(str(tmp_path / "m.usdc"))
    ap = Sdf.Path(PRIM + ".points")
    assert merged.ListTimeSamplesForPath(ap) == one.ListTimeSamplesForPath(ap)
    for t in one.ListTimeSamplesForPath(ap):
        assert np.array_equal(np.asarray(merged.QueryTimeSample(ap, t)),
                              np.asarray(one.QueryTimeSample(ap, t)))
    assert merged.customLayerData["dentfair"]["frames"] == "1001-1005"
    assert list(merged.customLayerData["dentfair"]["meshes"][PRIM]["frames"]) == [
        1001, 1002, 1003, 1004, 1005]
    res = run("merge", tmp_path / "a.usdc", tmp_path / "a.usdc", "-o", tmp_path / "x.usdc")
    assert res.exit_code == 2 and "overlap" in res.output and not (tmp_path / "x.usdc").exists()


@pytest.mark.parametrize("name", ["other_settings", "other_input", "not_a_chunk", "junk"])
def test_merge_refuses_what_is_not_a_chunk_of_the_same_run(tmp_path, name):
    """A chunk fixed with other settings, from another input, a layer that is not a dentfair
    chunk, or a file that is not USD: exit 2 naming it, and no output."""
    src = write_mesh_stage(tmp_path / "shot.usda", frames=4)
    assert run("fix", src, "-o", tmp_path / "a.usdc", "--frames", "1001-1002", *FAST).exit_code == 0
    other, extra, words = tmp_path / "b.usdc", ["--frames", "1003-1004"], ["b.usdc"]
    if name == "other_settings":
        extra += ["--strength", "0.5"]
        words += [PRIM, "settings differ", "strength", "0.5"]
    elif name == "other_input":
        src = write_mesh_stage(tmp_path / "other.usda", frames=4)
        words += ["other.usda", "same input stage"]
    if name in ("other_settings", "other_input"):
        assert run("fix", src, "-o", other, *extra, *FAST).exit_code == 0
    elif name == "not_a_chunk":
        other = tmp_path / "shot.usda"
        words = ["shot.usda", "not a dentfair override layer"]
    else:
        other.write_text("junk")
        words += ["not a readable USD layer"]
    res = run("merge", tmp_path / "a.usdc", other, "-o", tmp_path / "m.usdc")
    assert res.exit_code == 2, res.output
    for w in words:
        assert w in res.output, (w, res.output)
    assert not (tmp_path / "m.usdc").exists()


def _mesh_arrays(stage_path, name, t):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(stage_path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(PRIM))
    return (np.asarray(mesh.GetPointsAttr().Get(t)),
            np.asarray(mesh.GetPrim().GetAttribute(name).Get(t)),
            np.asarray(mesh.GetFaceVertexCountsAttr().Get()),
            np.asarray(mesh.GetFaceVertexIndicesAttr().Get()))


@pytest.mark.parametrize("kind", ["vertex", "faceVarying"])
def test_authored_normals_turn_with_the_fix(tmp_path, kind):
    """A cache's authored normals are written turned with the fix (they would shade the dent
    as before): on the composed stage they are the corrected surface's own normals, bit for
    bit the input's where the fix does not reach, the same whatever the worker count; with
    --normals keep only points are written."""
    from pxr import Sdf

    from dentfair_usd.core.normals import vertex_normals
    from dentfair_usd.core.topology import MeshTopology

    name = "normals" if kind == "vertex" else "primvars:normals"
    src = write_mesh_stage(tmp_path / "shot.usda", normals=kind)
    out, comp = tmp_path / "fix.usdc", tmp_path / "comp.usda"
    res = run("fix", src, "-o", out, "--stage", comp, *FAST)
    assert res.exit_code == 0, res.output
    assert f"normals: {name} ({kind}) turned with the fix" in res.output
    layer = Sdf.Layer.FindOrOpen(str(out))
    spec = layer.GetAttributeAtPath(PRIM + "." + name)
    assert spec.typeName == Sdf.ValueTypeNames.Normal3fArray
    assert "turned" in layer.customLayerData["dentfair"]["meshes"][PRIM]["normals"]
    for t in (1001.0, 1004.0):
        p0, n0, counts, idx = _mesh_arrays(src, name, t)
        p, n, _, _ = _mesh_arrays(comp, name, t)
        topo = MeshTopology(len(p), counts, idx)
        geo = vertex_normals(p, topo)
        moved = np.any(p != p0, axis=1)
        hit = np.isin(topo.corner_face, topo.corner_face[moved[idx]])
        reach = np.zeros(len(p), bool)
        reach[idx[hit]] = True  # vertices of the faces that moved
        if kind == "faceVarying":
            geo, reach = geo[idx], reach[idx]
        assert moved.sum() > 20 and (~reach).sum() > 20
        np.testing.assert_allclose(n, geo, atol=2e-6)
        assert n[~reach].tobytes() == n0[~reach].tobytes()
        assert np.abs(n[reach] - n0[reach]).max() > 0.05
    two = tmp_path / "two.usdc"
    assert run("fix", src, "-o", two, "--method", "laplacian", "--workers", "2").exit_code == 0
    ap = Sdf.Path(PRIM + "." + name)
    other = Sdf.Layer.FindOrOpen(str(two))
    for t in (1001.0, 1003.0):
        assert np.asarray(other.QueryTimeSample(ap, t)).tobytes() == \
            np.asarray(layer.QueryTimeSample(ap, t)).tobytes()
    res = run("inspect", src)
    assert res.exit_code == 0 and f"normals: {name} ({kind}), 4 time sample(s)" in res.output
    keep = tmp_path / "keep.usdc"
    res = run("fix", src, "-o", keep, "--normals", "keep", *FAST)
    assert res.exit_code == 0 and "kept as authored (--normals keep)" in res.output
    kept = Sdf.Layer.FindOrOpen(str(keep))
    assert list(kept.GetPrimAtPath(PRIM).attributes.keys()) == ["points"]


def test_indexed_normals_are_kept_and_said(tmp_path):
    from pxr import Sdf

    src = write_mesh_stage(tmp_path / "shot.usda", normals="indexed")
    res = run("fix", src, "-o", tmp_path / "fix.usdc", *FAST)
    assert res.exit_code == 0, res.output
    assert "primvars:normals (faceVarying) is indexed: kept as authored" in res.output
    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "fix.usdc"))
    assert list(layer.GetPrimAtPath(PRIM).attributes.keys()) == ["points"]
    assert "indexed" in layer.customLayerData["dentfair"]["meshes"][PRIM]["normals"]


def test_merge_joins_normals_too(tmp_path):
    from pxr import Sdf

    src = write_mesh_stage(tmp_path / "shot.usda", frames=4, normals="vertex")
    for name, frames in (("all", "1001-1004"), ("a", "1001-1002"), ("b", "1003-1004")):
        res = run("fix", src, "-o", tmp_path / f"{name}.usdc", "--frames", frames, *FAST)
        assert res.exit_code == 0, res.output
    res = run("merge", tmp_path / "a.usdc", tmp_path / "b.usdc", "-o", tmp_path / "m.usdc")
    assert res.exit_code == 0, res.output
    one, merged = (Sdf.Layer.FindOrOpen(str(tmp_path / f)) for f in ("all.usdc", "m.usdc"))
    for attr in ("points", "normals"):
        ap = Sdf.Path(PRIM + "." + attr)
        assert merged.ListTimeSamplesForPath(ap) == one.ListTimeSamplesForPath(ap) == [
            1001, 1002, 1003, 1004]
        for t in one.ListTimeSamplesForPath(ap):
            assert np.asarray(merged.QueryTimeSample(ap, t)).tobytes() == \
                np.asarray(one.QueryTimeSample(ap, t)).tobytes()
    assert "turned" in merged.customLayerData["dentfair"]["meshes"][PRIM]["normals"]


def test_report(tmp_path):
    import json

    src = write_mesh_stage(tmp_path / "shot.usda")
    res = run("fix", src, "-o", tmp_path / "fix.usdc", "--report", tmp_path / "rep", *FAST)
    assert res.exit_code == 0, res.output
    data = json.loads((tmp_path / "rep" / "report.json").read_text())
    rows = data["meshes"][PRIM]
    assert [r["frame"] for r in rows] == [1001, 1002, 1003, 1004]
    assert all(r["max_correction"] > 0 and r["moved"] > 0 for r in rows)
    assert "<svg" in (tmp_path / "rep" / "report.html").read_text()
    res = run("report", src, tmp_path / "fix.usdc", "-o", tmp_path / "rep2")
    assert res.exit_code == 0, res.output
    rows2 = json.loads((tmp_path / "rep2" / "report.json").read_text())["meshes"][PRIM]
    for a, b in zip(rows, rows2, strict=True):
        assert b["n_seeds"] == a["n_seeds"] and b["moved"] == a["moved"]
        assert abs(b["max_correction"] - a["max_correction"]) < 1e-5


def test_the_command_line_starts_without_scipy_or_pxr():
    # Workers start before the parent loads the heavy modules (their start-up overlaps), and
    # `dentfair --help` stays quick: importing the CLI and the top-level names must not pull
    # in numpy (0.1 s), scipy or pxr; the geometry names load on first use.
    code = ("import sys, dentfair_usd, dentfair_usd.cli, dentfair_usd.errors; "
            "heavy = [m for m in ('numpy', 'scipy', 'pxr') if m in sys.modules]; "
            "assert not heavy, heavy; "
            "from dentfair_usd import remove_dents; assert 'scipy' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
