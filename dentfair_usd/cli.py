"""The ``dentfair`` command line: ``fix``, ``inspect``, ``setup``, ``merge``, ``report``.

Exit status: 0 done; 2 bad input or usage (the message names file, prim and frame, and no
output file is left behind); 1 an internal failure.
"""

from __future__ import annotations

import dataclasses
import os
import re
import signal
import sys
import threading
import traceback
from collections.abc import Callable
from typing import Any

import click

from . import __version__
from .core import options as _options
from .core.options import DentFairOptions
from .frames import format_frames, parse_frames

__all__ = ["main", "cli", "option_choices", "option_docs", "option_flags"]

_TYPES = {"float": float, "int": int, "str": str}


def option_choices() -> dict[str, tuple[str, ...]]:
    """Allowed values of the string options, by the core's convention of a module-level tuple
    named after the field (``mode`` -> ``MODES``, ``fill`` -> ``FILLS``)."""
    out = {}
    for f in dataclasses.fields(DentFairOptions):
        choices = getattr(_options, f.name.upper() + "S", None)
        if str(f.type) == "str" and isinstance(choices, tuple):
            out[f.name] = choices
    return out


def option_docs() -> dict[str, str]:
    """One-line help per option, from the numpydoc ``Attributes`` of ``DentFairOptions``."""
    doc = DentFairOptions.__doc__ or ""
    out: dict[str, str] = {}
    for m in re.finditer(r"^    (\w+) : [^\n]*\n((?:        [^\n]*\n?)+)", doc, flags=re.M):
        out[m.group(1)] = " ".join(m.group(2).split())
    return out


def option_flags(skip: tuple[str, ...] = ()) -> Callable:
    """Decorator adding one ``--flag`` per ``DentFairOptions`` field (default ``None``: the
    schema's value, else the dataclass default, applies)."""
    docs = option_docs()
    choices = option_choices()
    defaults = DentFairOptions()

    def deco(f: Callable) -> Callable:
        for fld in reversed(dataclasses.fields(DentFairOptions)):
            if fld.name in skip:
                continue
            kind = click.Choice(choices[fld.name]) if fld.name in choices else \
                _TYPES[str(fld.type)]
            help_ = f"{docs.get(fld.name, '')} [default: {getattr(defaults, fld.name)}]"
            f = click.option("--" + fld.name.replace("_", "-"), fld.name, type=kind,
                             default=None, help=help_)(f)
        return f

    return deco


def _overrides(kwargs: dict[str, Any]) -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(DentFairOptions)}
    return {k: kwargs.pop(k) for k in list(kwargs) if k in names}


class _Progress:
    """A bar on a terminal; flushed ``Progress: NN%`` lines otherwise (farm log parsers)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.tty = sys.stdout.isatty()
        self.bar = None
        self.last = -1

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        if self.tty:
            if self.bar is None:
                self.bar = click.progressbar(length=total, label="Fixing frames")
                self.bar.__enter__()
            self.bar.update(1)
            if done == total:
                self.bar.__exit__(None, None, None)
        else:
            pct = int(100 * done / max(total, 1))
            if pct != self.last:
                self.last = pct
                click.echo(f"Progress: {pct}%")
                sys.stdout.flush()


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread (a BaseException: no ``except Exception`` on the
    way up swallows it), so that the writers' context managers remove their temporary files
    as on an error. Farm schedulers stop a job with SIGTERM; without this it left a
    ``.NAME.PID.*.tmp.usdc`` and the folder it had made."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Terminated()


def _run(fn: Callable[[], Any]) -> Any:
    """Map errors to exit codes: input error -> 2, anything else -> 1 (a run error, such as
    a killed worker, without a traceback); SIGTERM -> 143 and Ctrl-C -> 130, each after the
    run's clean-up."""
    from .errors import DentFairInputError, DentFairRunError

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main else None
    try:
        return fn()
    except DentFairInputError as exc:
        click.echo(f"dentfair: error: {exc}", err=True)
        sys.exit(2)
    except DentFairRunError as exc:
        click.echo(f"dentfair: error: {exc}", err=True)
        sys.exit(1)
    except click.exceptions.Exit:
        raise
    except KeyboardInterrupt:
        click.echo("dentfair: interrupted", err=True)
        sys.exit(130)
    except _Terminated:
        click.echo("dentfair: terminated (SIGTERM)", err=True)
        sys.exit(143)
    except Exception as exc:  # noqa: BLE001 - the CLI's last resort, traceback shown
        traceback.print_exc()
        click.echo(f"dentfair: internal error: {type(exc).__name__}: {exc}", err=True)
        sys.exit(1)
    finally:
        if main:  # None: a handler not set from Python, which cannot be put back
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _frames(text: str | None) -> list[float] | None:
    if text is None:
        return None
    try:
        return parse_frames(text)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--frames") from None


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="dentfair")
def cli() -> None:
    """Remove dents and wrinkles from time-sampled USD mesh caches, non-destructively."""


@cli.command()
@click.argument("input", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Override layer to write (.usdc or .usda).")
@click.option("--prim", "prims", multiple=True, metavar="PATH",
              help="Mesh to fix (repeatable). Default: every mesh with DentFairAPI.")
@click.option("--frames", metavar="RANGE",
              help="Frames, e.g. 1001-1100, 1001-1100x2, 1001,1005,1010-1020. "
                   "Default: every authored time sample.")
@click.option("--workers", type=int, default=None,
              help="Processes computing frames: this one and N-1 spawned children "
                   "(default: one per CPU).")
@click.option("--scheduler", metavar="ADDRESS",
              help="Dask distributed scheduler address (needs the dask extra).")
@click.option("--stage", "composed", type=click.Path(dir_okay=False), metavar="COMPOSED",
              help="Also write a stage with subLayers [OVERRIDE, INPUT].")
@click.option("--report", "report_dir", type=click.Path(file_okay=False), metavar="DIR",
              help="Also write report.json and report.html into DIR.")
@click.option("--normals", type=click.Choice(["carry", "keep"]), default="carry",
              show_default=True,
              help="A mesh's authored normals (normals or primvars:normals): turned with the "
                   "fix and written beside the points, or kept as authored (points only).")
@click.option("-q", "--quiet", is_flag=True, help="No progress or summary.")
@option_flags()
def fix(input: str, output: str, prims: tuple[str, ...], frames: str | None,
        workers: int | None, scheduler: str | None, composed: str | None,
        report_dir: str | None, normals: str, quiet: bool, **knobs: Any) -> None:
    """Fix INPUT's meshes and write the corrections to an override layer."""
    from .runner import FixRequest, default_workers, run_fix

    req = FixRequest(input=input, output=output, prims=prims, frames=_frames(frames),
                     overrides=_overrides(knobs),
                     workers=default_workers() if workers is None else workers,
                     scheduler=scheduler, composed=composed, report_dir=report_dir,
                     normals=normals)
    summary = _run(lambda: run_fix(req, progress=_Progress(quiet)))
    if quiet:
        return
    click.echo(f"Processed {summary.frames} frame(s) in {summary.seconds:.1f} s")
    for mesh, rows in summary.stats.items():
        seeds = [r["n_seeds"] for r in rows]
        click.echo(f"  {mesh}: {len(rows)} frame(s), seeds per frame "
                   f"min {min(seeds)} / mean {sum(seeds) / len(seeds):.1f} / max {max(seeds)}, "
                   f"largest correction {max(r['max_correction'] for r in rows):.5g}")
        if mesh in summary.normals:
            click.echo(f"    normals: {summary.normals[mesh]}")
        if mesh in summary.coverage:
            click.echo(f"    note: {summary.coverage[mesh]}")
    click.echo(f"Override layer: {summary.output}")
    if summary.composed:
        click.echo(f"Composed stage: {summary.composed}")
    if summary.report_dir:
        click.echo(f"Report: {os.path.join(summary.report_dir, 'report.html')}")


@cli.command()
@click.argument("input", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
def inspect(input: str, as_json: bool) -> None:
    """List INPUT's meshes: points, faces, time samples, schema settings, envelope coverage."""

    def go() -> list[dict[str, Any]]:
        from pxr import UsdGeom

        from .usd.errors import DentFairInputError
        from .usd.reading import authored_normals, open_stage, read_envelope
        from .usd.schema import has_api, read_schema_settings

        stage = open_stage(input)
        rows = []
        for prim in stage.Traverse():
            if not prim.IsA(UsdGeom.Mesh):
                continue
            mesh = UsdGeom.Mesh(prim)
            samples = mesh.GetPointsAttr().GetTimeSamples()
            pts = mesh.GetPointsAttr().Get(samples[0] if samples else None)
            counts = mesh.GetFaceVertexCountsAttr().Get(samples[0] if samples else None)
            n = len(pts) if pts is not None else 0
            row: dict[str, Any] = {
                "prim": str(prim.GetPath()), "dentfair_api": has_api(prim), "points": n,
                "faces": len(counts) if counts is not None else 0,
                "time_samples": len(samples),
                "frames": format_frames(samples) if samples else "default only",
                "settings": read_schema_settings(prim),
            }
            try:
                env = read_envelope(prim, samples[0] if samples else None, n, input)
                row["envelope"] = {"painted": float((env > 0).mean()) if n else 0.0,
                                   "full": float((env >= 1).mean()) if n else 0.0}
            except DentFairInputError as exc:
                row["envelope"] = {"error": exc.message}
            attr, interp, indexed = authored_normals(prim)
            if attr is not None:
                row["normals"] = {"attribute": attr.GetName(), "interpolation": interp,
                                  "indexed": indexed,
                                  "time_samples": attr.GetNumTimeSamples()}
            rows.append(row)
        return rows

    rows = _run(go)
    if as_json:
        import json

        click.echo(json.dumps(rows, indent=1))
        return
    if not rows:
        click.echo(f"{input}: no UsdGeom.Mesh")
    for r in rows:
        api = "DentFairAPI" if r["dentfair_api"] else "no DentFairAPI"
        click.echo(f"{r['prim']}  [{api}]")
        click.echo(f"  {r['points']} points, {r['faces']} faces, {r['time_samples']} time "
                   f"sample(s): {r['frames']}")
        env = r["envelope"]
        if "error" in env:
            click.echo(f"  envelope: {env['error']}")
        else:
            click.echo(f"  envelope: {100 * env['painted']:.1f}% of points painted, "
                       f"{100 * env['full']:.1f}% at full strength")
        if "normals" in r:
            nr = r["normals"]
            click.echo(f"  normals: {nr['attribute']} ({nr['interpolation']}"
                       f"{', indexed' if nr['indexed'] else ''}), {nr['time_samples']} time "
                       "sample(s)")
        if r["settings"]:
            click.echo("  settings: " + ", ".join(f"{k}={v}" for k, v in r["settings"].items()))


@cli.command()
@click.argument("input", type=click.Path(dir_okay=False))
@click.option("--prim", "prims", multiple=True, required=True, metavar="PATH",
              help="Mesh to set up (repeatable).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Layer to write the set-up into (sublayer it over the input).")
@click.option("--envelope", "value", type=click.FloatRange(0, 1), default=1.0, show_default=True,
              help="Constant envelope value (without --sphere).")
@click.option("--sphere", nargs=4, type=float, default=None, metavar="X Y Z R",
              help="Paint a smooth falloff: 1 at the centre, 0 beyond radius R, in the "
                   "mesh's own coordinates on its rest pose.")
@option_flags(skip=("method",))
def setup(input: str, prims: tuple[str, ...], output: str, value: float,
          sphere: tuple[float, float, float, float] | None, **knobs: Any) -> None:
    """Apply DentFairAPI to meshes of INPUT and author an envelope, in a layer of its own."""
    from .usd.authoring import run_setup

    settings = {k: v for k, v in _overrides(knobs).items() if v is not None}
    path = _run(lambda: run_setup(input, list(prims), output, value=value, sphere=sphere,
                                  settings=settings))
    click.echo(f"Set-up layer: {path}")


@cli.command()
@click.argument("chunks", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Override layer to write.")
def merge(chunks: tuple[str, ...], output: str) -> None:
    """Join override layers written for frame chunks into one."""
    from .runner import run_merge

    click.echo(f"Merged override layer: {_run(lambda: run_merge(list(chunks), output))}")


@cli.command()
@click.argument("input", type=click.Path(dir_okay=False))
@click.argument("override", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False),
              help="Report folder.")
def report(input: str, override: str, output: str) -> None:
    """Make the report folder for an existing result (INPUT and its OVERRIDE layer)."""
    from .report import report_from_result

    click.echo(f"Report: {_run(lambda: report_from_result(input, override, output))}")


def main(argv: list[str] | None = None) -> None:
    """Console entry point; click usage errors exit with 2."""
    cli.main(args=argv, prog_name="dentfair")
