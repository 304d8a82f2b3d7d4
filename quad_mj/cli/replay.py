"""``quad-mj replay FILE.rrd [--report DIR]``: a recording in the Rerun viewer, or its report
(:mod:`quad_mj.viz.replay` says what the report holds)."""

from __future__ import annotations

from pathlib import Path

from quad_mj.cli.args import parse_overrides
from quad_mj.eval.metrics import format_table
from quad_mj.viz import replay as _replay


def _print_report(report: dict) -> None:
    print(f"{report['file']}: task {report['task'] or '?'}, {report['num_samples']} samples "
          f"({report['duration']:.3f} s), success {report['success']}, crashed {report['crashed']}")
    print(format_table(report["metrics"], names=("value",)))
    print("wrote " + ", ".join(report["figures"] + [str(Path(report["figures"][0]).parent / "metrics.json")]))


USAGE = "usage: quad-mj replay FILE.rrd [--report DIR]"


def main(args: list[str]) -> int:
    """``quad-mj replay FILE.rrd [--report DIR]`` (also ``report=DIR``)."""

    pairs, rest = parse_overrides(list(args))
    report_dir = pairs.pop("report", None)
    if pairs:
        raise ValueError(f"unknown option(s) {sorted(pairs)}; {USAGE}")
    files, want_report = [], report_dir is not None
    it = iter(rest)
    for arg in it:
        if arg in ("-h", "--help"):
            print(USAGE)
            print(_replay.__doc__.split("\n\n", 2)[1])
            return 0
        if arg == "--report":
            want_report = True
            nxt = next(it, None)
            if nxt is not None and not nxt.endswith(".rrd"):
                report_dir = nxt
            elif nxt is not None:
                files.append(nxt)
        elif arg.startswith("--report="):
            want_report, report_dir = True, arg.split("=", 1)[1]
        elif arg.startswith("-"):
            raise ValueError(f"unknown flag {arg!r}; {USAGE}")
        else:
            files.append(arg)
    if len(files) != 1:
        raise ValueError(f"expected one recording, got {len(files)}; {USAGE}")
    path = Path(files[0])
    if not want_report:
        ok, why = _replay.viewer_available()
        if ok:
            _replay.read_flight(path)  # a clear error for a broken file before the viewer starts
            return _replay.open_in_viewer(path)
        print(f"quad-mj replay: not opening the viewer: {why}; writing the report instead")
    _print_report(_replay.write_report(path, report_dir))
    return 0
