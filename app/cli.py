"""The `epdem` command line."""
from __future__ import annotations

import argparse
import sys

from . import materials as M
from .errors import UserError, check_writable


def _contact(args) -> int:
    from . import contact_driver as cd
    for option, path in (("--out", args.out), ("--rrd", args.rrd)):
        if path:
            check_writable(path, option)
    if args.paper_history:
        if args.out or args.history:
            raise UserError("contact: --paper-history drives the paper's own histories: drop --history/--out "
                            "(give --rrd to record the loops)")
        names = ["A", "B", "C", "D"] if args.paper_history == "all" else [args.paper_history]
        runs = cd.paper_runs(names, normal_unloading=args.normal_unloading, tangential_history=args.tangential_history)
        print(cd.format_paper_table(cd.paper_table(runs)))
        if args.rrd:
            info = cd.record_rrd(args.rrd, [(f"history {name}, {model}", res) for name, model, res in runs],
                                 f"paper histories {args.paper_history}")
            print(f"recorded {info['path']} ({info['bytes'] / 1024:.0f} KiB)")
        return 0
    if not (args.model and args.material and args.history and args.out):
        raise UserError("contact: give --model, --material, --history and --out (or --paper-history A|B|C|D|all)")
    mode, a, b = cd.read_history(args.history)
    mat, r_i, r_j = cd.load_material(args.material)
    driver = cd.ContactDriver(args.model, mat, r_i, r_j, normal_unloading=args.normal_unloading,
                              tangential_history=args.tangential_history)
    result = driver.run(mode, a, b)
    cd.write_csv(args.out, result)
    print(f"wrote {args.out}: {len(a)} steps, max |P| = {abs(result['normal_force']).max():.6g} N, "
          f"max |Q| = {abs(result['tangential_force']).max():.6g} N")
    if args.rrd:
        label = f"{args.model} {args.material}"
        info = cd.record_rrd(args.rrd, [(label, result)], label)
        print(f"recorded {info['path']} ({info['bytes'] / 1024:.0f} KiB)")
    return 0


def _run(args) -> int:
    from . import runner
    from .run_options import RunOptions
    return runner.run_command(args.scene, args.set or [], RunOptions.from_args(args))


def _validate(args) -> int:
    from .scene import load_scene
    scene = load_scene(args.scene, args.set or [])
    print(f"{args.scene}: ok — {scene.particles.radius.shape[0]} particles, {len(scene.walls)} walls, "
          f"model {scene.contact_model}, duration {scene.duration} s")
    return 0


def _view(args) -> int:
    import subprocess
    return subprocess.call(["rerun", args.rrd])


def _study(args) -> int:
    from .studies import convergence, restitution, stability
    return {"convergence": convergence, "restitution": restitution, "stability": stability}[args.study].command(args)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("epdem")
    except PackageNotFoundError:
        return "(source tree, not installed)"


def _sweep(args) -> int:
    from . import sweep
    return sweep.command(args)


def _add_run_options(p, threads_help=None) -> None:
    """The options of a run, shared by `run` and `sweep` (which passes them to every run)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--duration", type=float, help="simulated time (s); with --resume, the total time")
    g.add_argument("--steps", type=int, help="number of steps")
    p.add_argument("--dt", type=float)
    p.add_argument("--arch", choices=["cpu", "cuda", "vulkan"], default="cpu")
    p.add_argument("--precision", choices=["f32", "f64"])
    p.add_argument("--threads", type=int, help=threads_help)
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--no-ledger", action="store_true", help="compile the energy ledger out (faster; no energy balance)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser. It imports nothing that loads Taichi, so --help, --version and
    validate start fast and print no Taichi banner."""
    from epdem.kernels.laws import registry
    from epdem.kernels.model_names import MODEL_NAMES
    p = argparse.ArgumentParser(prog="epdem", description="DEM granular flow with the Vu-Quoc–Zhang elasto-plastic contact pair")
    p.add_argument("--version", action="version", version=f"epdem {_version()}")
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("contact", help="drive a single contact through a displacement or force history")
    c.add_argument("--model", choices=MODEL_NAMES, help="the contact model; "
                   + "; ".join(registry.model_summary(name) for name in MODEL_NAMES))
    c.add_argument("--material", help="preset name (aluminium-paper) or a material YAML file")
    c.add_argument("--history", help="CSV with overlap,tangential (m) or normal_force,tangential_force (N)")
    c.add_argument("--out", help="output CSV")
    c.add_argument("--rrd", help="also record the P–δn and Q–δ loops to this Rerun file")
    c.add_argument("--normal-unloading", default=M.DEFAULT_NORMAL_UNLOADING,
                   help="unloading law of the elastoplastic NFD: " + " | ".join(M.NORMAL_UNLOADING_LAWS)
                        + f" (default {M.DEFAULT_NORMAL_UNLOADING}; docs/contact-models.md)")
    c.add_argument("--tangential-history", default=M.DEFAULT_TANGENTIAL_HISTORY,
                   help="how the elastic and elastoplastic TFD carries its history: " + " | ".join(M.TANGENTIAL_HISTORIES)
                        + f" (default {M.DEFAULT_TANGENTIAL_HISTORY}; docs/contact-models.md)")
    c.add_argument("--paper-history", choices=["A", "B", "C", "D", "all"],
                   help="run Table 1 of the paper through the elastic and elasto-plastic models and print Q_max and β")
    c.set_defaults(func=_contact)

    r = sub.add_parser("run", help="run a scene")
    r.add_argument("scene")
    r.add_argument("--rrd", help="recording path (default: <scene name>.rrd in the working directory)")
    _add_run_options(r)
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key (repeatable)")
    r.add_argument("--summary", help="write a JSON summary")
    r.add_argument("--state", help="write the final state (NPZ; resumable with --resume)")
    r.add_argument("--resume", metavar="STATE", help="continue from a state written by --state or --checkpoint-every "
                   "(--duration is then the total simulated time, --steps the steps to add)")
    r.add_argument("--checkpoint-every", type=float, metavar="T",
                   help="write a resumable state every T s of simulated time (to --state, or <scene>.checkpoint.npz)")
    r.add_argument("--dump", metavar="DIR", help="write per-particle arrays (NPZ, one file per dump) into DIR")
    r.add_argument("--dump-every", type=float, metavar="T", help="dump interval in s of simulated time "
                   "(default: the scene's record.every)")
    r.add_argument("--vtk", metavar="DIR", help="write VTK files for ParaView into DIR: particles per frame, "
                   "walls, and a .pvd time series (docs/outputs.md)")
    r.add_argument("--vtk-every", type=float, metavar="T", help="VTK frame interval in s of simulated time "
                   "(default: the scene's record.every)")
    r.set_defaults(func=_run)

    s = sub.add_parser("sweep", help="parameter sweeps and seed ensembles of a scene, on Dask (docs/sweeps.md)")
    s.add_argument("scene")
    s.add_argument("--vary", action="append", metavar="KEY=V1,V2,…",
                   help="a scene key and its values (YAML, split on top-level commas); repeatable: the product runs")
    s.add_argument("--seeds", type=int, metavar="N", help="N seeds per point: base + 0 … N−1 in every generator's seed")
    s.add_argument("--seed-key", action="append", metavar="KEY", help="the key(s) --seeds varies (default: every "
                   "generator's seed)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key in every run")
    s.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://host:8786); default: "
                   "a local cluster sized to this machine")
    s.add_argument("--workers", type=int, help="runs at once on the local cluster (default: cores / --threads)")
    s.add_argument("--metric", metavar="PATH", help="plot this summary field (dotted path, e.g. "
                   "discharge.steady_rate_kg_s) against each varied key")
    s.add_argument("--retry-failed", action="store_true", help="run the runs that failed last time again")
    s.add_argument("--out", required=True, metavar="DIR", help="results folder (a rerun skips the runs done there)")
    _add_run_options(s, threads_help="threads of each run (default: cores / --workers, or 1)")
    s.set_defaults(func=_sweep)

    v = sub.add_parser("validate", help="check a scene without running it")
    v.add_argument("scene")
    v.add_argument("--set", action="append", metavar="KEY=VALUE")
    v.set_defaults(func=_validate)

    st = sub.add_parser("study", help="convergence, restitution and stability studies (docs/validation.md)")
    ss = st.add_subparsers(dest="study", required=True)
    sc = ss.add_parser("convergence", help="error against run time over multiples of the auto dt")
    sc.add_argument("scene")
    sc.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key (repeatable)")
    sc.add_argument("--dt-factors", default="4,2,1,0.5,0.25", help="multiples of the auto dt (default 4,2,1,0.5,0.25)")
    sc.add_argument("--precision", default="f64", help="f32, f64 or f32,f64 (default f64)")
    sc.add_argument("--models", help="contact models, comma-separated (default: the scene's)")
    sr = ss.add_parser("restitution", help="restitution against impact speed and tangential rebound against incidence")
    sr.add_argument("--models", default=",".join(MODEL_NAMES), help="contact models (default: all)")
    sr.add_argument("--precision", default="f64", help="f32, f64 or f32,f64 (default f64)")
    sb = ss.add_parser("stability", help="stiff and extreme cases at 1, 2, 4, 8 × the auto dt")
    sb.add_argument("--models", default="elastoplastic", help="elastoplastic, elastic, walton-braun (default elastoplastic)")
    sb.add_argument("--precision", default="f64,f32", help="default f64,f32")
    sb.add_argument("--dt-factors", default="1,2,4,8", help="multiples of the auto dt (default 1,2,4,8)")
    sb.add_argument("--bed-steps", type=int, default=100_000, help="steps of the dense-bed case (default 100000)")
    for q in (sc, sr, sb):
        q.add_argument("--out", default="study", help="output folder (default ./study)")
        q.add_argument("--threads", type=int, help="CPU threads of each run")
        q.set_defaults(func=_study)

    w = sub.add_parser("view", help="open a recording in the Rerun viewer")
    w.add_argument("rrd")
    w.set_defaults(func=_view)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except UserError as exc:
        print(f"epdem: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("epdem: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
