"""``quad-mj replay FILE.rrd [--report DIR]``: a recording in the Rerun viewer, or its report
(:mod:`quad_mj.viz.replay` says what the report holds)."""

from __future__ import annotations

from pathlib import Path

from quad_mj.cli.args import Flag, Option, Spec, UsageError
from quad_mj.eval.metrics import format_table
from quad_mj.viz import replay as _replay


def _print_report(report: dict) -> None:
    print(f"{report['file']}: task {report['task'] or '?'}, {report['num_samples']} samples "
          f"({report['duration']:.3f} s), success {report['success']}, crashed {report['crashed']}")
    print(format_table(report["metrics"], names=("value",)))
    print("wrote " + ", ".join(report["figures"] + [str(Path(report["figures"][0]).parent / "metrics.json")]))


SPEC = Spec(
    "replay", "Open a flight recording (.rrd) in the Rerun viewer, or read it back and write its report: "
              "the Table II metrics recomputed from the trajectory and the paper's Fig. 4/5-style figures.",
    options=(Option("report", "write the report into this directory instead of opening the viewer",
                    default_text="FILE_report beside the file, when there is no viewer or with --report"),),
    flags=(Flag("--report", "write the report (optionally followed by its directory) instead of opening the viewer"),),
    positionals="FILE.rrd",
    description="Without a display (DISPLAY / WAYLAND_DISPLAY unset) or the rerun viewer binary, the report is "
                "written instead of opening the viewer.",
    examples=("quad-mj replay demo_run/eval/flight_00.rrd",
              "quad-mj replay demo_run/eval/flight_00.rrd --report demo_run/flight_report"),
)


def main(args: list[str]) -> int:
    """``quad-mj replay FILE.rrd [--report DIR]`` (also ``report=DIR``)."""
    argv, it = [], iter(args)
    for arg in it:                       # --report DIR and --report=DIR as report=DIR
        if arg == "--report":
            argv.append(arg)
            nxt = next(it, None)
            if nxt is not None:
                argv.append(f"report={nxt}" if not nxt.endswith(".rrd") and "=" not in nxt else nxt)
        elif arg.startswith("--report="):
            argv += ["--report", "report=" + arg.split("=", 1)[1]]
        else:
            argv.append(arg)
    p = SPEC.parse(argv)
    report_dir, want_report = p["report"], "--report" in p.flags or "report" in p.given
    if len(p.positionals) != 1:
        raise UsageError(f"expected one recording, got {len(p.positionals)}; {SPEC.usage()}")
    path = Path(p.positionals[0])
    if not want_report:
        ok, why = _replay.viewer_available()
        if ok:
            _replay.read_flight(path)  # a clear error for a broken file before the viewer starts
            return _replay.open_in_viewer(path)
        print(f"quad-mj replay: not opening the viewer: {why}; writing the report instead")
    _print_report(_replay.write_report(path, report_dir))
    return 0
