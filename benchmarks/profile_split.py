"""Where a training run's wall time goes: py-spy samples of a ``quad-mj train`` process, split
into the parts of a step (acting, env, replay sampling, the update's forward and backward passes,
the optimizer step, the target update, evaluations) and, with ``--native``, each part of the
update into matmul arithmetic, thread synchronization and the rest (dispatch, autograd,
elementwise kernels, allocation).

    python benchmarks/profile_split.py --start 30 --seconds 60 -- \\
        quad-mj train algo=td3 task=goal3d profile=fast3d seed=10 train.max_minutes=2 out=runs/prof_td3
    python benchmarks/profile_split.py --native --seconds 20 --json split.json -- quad-mj train ...
    python benchmarks/profile_split.py --raw samples.txt        # split an existing py-spy --format raw file

It starts the command, waits ``--start`` seconds (past the random frames and the first
compilations), records the command's process with ``py-spy record --format raw`` for
``--seconds`` at ``--rate`` Hz, lets the command finish (or stops it with ``--stop``), and prints
the split as a table (``--json`` also writes it). Samples are of the trainer's process only: the
collector's worker processes (``collector.backend=async`` and the others) are not sampled, so
there the env's time shows as the wait for the next batch. py-spy needs permission to read the
process (ptrace); in a container that may need ``--cap-add SYS_PTRACE``. Note what else runs on
the machine: a sample is wall time, and another job on the same cores stretches every part.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

PARTS = ("start-up (imports)", "acting", "env", "collector bookkeeping", "waiting for the collector", "replay sampling",
         "update: forward", "update: backward", "update: optimizer step", "update: target update",
         "update: other Python", "evaluation", "checkpoints and logs", "other")
"""The parts of a step, in the order they are printed."""

NATIVE = ("matmul arithmetic", "thread synchronization", "dispatch, autograd, elementwise, allocation")
"""What the update's samples are doing at the native level (``--native``)."""


def _has(frames: list[str], *needles: str) -> bool:
    return any(n in f for f in frames for n in needles)


def part_of(frames: list[str]) -> str:
    """The part of a training step one stack (outermost frame first) belongs to."""
    if _has(frames, "_find_and_load (<frozen importlib", "<frozen importlib._bootstrap>"):
        return "start-up (imports)"
    if _has(frames, "quad_mj/rl/evaluate.py", "quad_mj/eval/"):
        return "evaluation"
    if _has(frames, "sample_and_update (quad_mj/rl/updates.py", "PPOLearner.update (quad_mj/rl/updates.py",
            "OffPolicyLearner.update (quad_mj/rl/updates.py"):
        if _has(frames, "_sample_tensors (quad_mj/rl/updates.py", "ReplayBuffer.sample"):
            return "replay sampling"
        if _has(frames, "Tensor.backward (torch/_tensor.py", "backward (torch/autograd/__init__.py") or any(
                f.startswith("grad (torch/autograd/__init__.py") for f in frames):   # DirectAdam's torch.autograd.grad
            return "update: backward"
        if _has(frames, "_TargetLerp", "foreach_lerp", "SoftUpdate"):
            return "update: target update"
        if _has(frames, "torch/optim/", "clip_grad_norm", "DirectAdam.step (quad_mj/rl/updates.py"):
            return "update: optimizer step"
        if _has(frames, "_losses (quad_mj/rl/updates.py", "_MLP.__call__", "Actor.__call__",
                "torchrl/objectives/", "value_estimator", "_minibatch_step", "_gae"):
            return "update: forward"
        return "update: other Python"
    if _has(frames, "quad_mj/envs/", "quad_mj/sim/"):
        return "env"
    if _has(frames, "quad_mj/rl/agents.py", "torchrl/modules/", "tensordict/nn/"):
        return "acting"
    if _has(frames, "torchrl/collectors/"):
        if _has(frames, "queue", "recv", "poll", "_wait", "Event.wait"):
            return "waiting for the collector"
        return "collector bookkeeping"
    if _has(frames, "quad_mj/rl/checkpoint.py", "quad_mj/rl/runlog.py", "torch/serialization.py",
            "tensorboard", "quad_mj/viz/"):
        return "checkpoints and logs"
    return "other"


def native_of(frames: list[str]) -> str:
    """What the innermost frame of a ``--native`` stack is doing."""
    leaf = frames[-1].lower()
    if "gemm" in leaf or "mkl_blas" in leaf:
        return "matmul arithmetic"
    if any(k in leaf for k in ("gomp", "libomp", "kmp", "omp_", "futex", "pthread", "sched_yield",
                               "libiomp")):
        return "thread synchronization"
    return "dispatch, autograd, elementwise, allocation"


def split(raw: str) -> dict:
    """Sample counts of a py-spy ``--format raw`` file (one ``frame;frame;... count`` per line),
    by part and, for the update's parts, by native activity."""
    parts: Counter = Counter()
    native: dict[str, Counter] = {}
    total, native_frames = 0, False
    for line in raw.splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        frames = [f for f in stack.split(";") if f and not f.startswith("process ") and not f.startswith("thread ")]
        n = int(count)
        total += n
        native_frames = native_frames or any(".so" in f for f in frames)
        part = part_of(frames)
        parts[part] += n
        if part.startswith("update") or part == "replay sampling":
            native.setdefault(part, Counter())[native_of(frames)] += n
    return {"samples": total, "parts": {p: parts[p] for p in PARTS if parts[p]},
            "native": {p: dict(c) for p, c in native.items()}, "native_frames": native_frames}


def table(result: dict, native: bool) -> str:
    total = max(result["samples"], 1)
    lines = ["| part | share of wall time |" + (" matmul | thread sync | dispatch and the rest |" if native else ""),
             "|---|---:|" + ("---:|---:|---:|" if native else "")]
    for part, n in result["parts"].items():
        row = f"| {part} | {100 * n / total:.1f} % |"
        if native:
            c = result["native"].get(part)
            row += "".join(f" {100 * c.get(k, 0) / n:.0f} % |" for k in NATIVE) if c else " | | |"
        lines.append(row)
    update = sum(n for p, n in result["parts"].items() if p.startswith("update") or p == "replay sampling")
    lines.append(f"\n{result['samples']} samples; the update (with its replay sampling) {100 * update / total:.1f} %")
    if native:
        agg = Counter()
        for c in result["native"].values():
            agg.update(c)
        if update:
            lines.append("inside the update: " + ", ".join(f"{k} {100 * agg.get(k, 0) / update:.0f} %" for k in NATIVE))
    return "\n".join(lines)


def record(command: list[str], start: float, seconds: float, rate: int, native: bool, stop: bool) -> str:
    if shutil.which("py-spy") is None:
        raise SystemExit("py-spy is not installed: pip install py-spy")
    proc = subprocess.Popen(command)
    try:
        deadline = time.monotonic() + start
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise SystemExit(f"the command ended (exit {proc.returncode}) before --start {start} s")
            time.sleep(0.2)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "raw.txt"
            spy = ["py-spy", "record", "--pid", str(proc.pid), "--format", "raw", "-o", str(out),
                   "-d", str(int(seconds)), "-r", str(rate), "--nonblocking"] + (["--native"] if native else [])
            if native:
                spy.remove("--nonblocking")      # native unwinding needs the process paused
            done = subprocess.run(spy, capture_output=True, text=True)
            if not out.exists():
                raise SystemExit(f"py-spy wrote nothing:\n{done.stderr.strip()}")
            raw = out.read_text()
        if stop and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        proc.wait()
        return raw
    finally:
        if proc.poll() is None:
            proc.kill()


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--start", type=float, default=30.0, help="seconds to wait before sampling (default 30)")
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds to sample (default 60)")
    ap.add_argument("--rate", type=int, default=100, help="samples per second (default 100)")
    ap.add_argument("--native", action="store_true", help="also sample native frames: the update's matmul share")
    ap.add_argument("--stop", action="store_true", help="stop the command (SIGINT: a clean stop) after sampling")
    ap.add_argument("--raw", type=Path, help="split this py-spy --format raw file instead of running a command")
    ap.add_argument("--json", type=Path, help="also write the split into this docs/results file (a profile of its "
                                              "data.profiles, replaced when one of the same --label is there)")
    ap.add_argument("--label", default=None, help="the profile's name in --json (default: the command line)")
    ap.add_argument("--machine", default=None, help="the machine and what else ran on it, for --json")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="-- then the training command line")
    a = ap.parse_args(argv)
    command = a.command[1:] if a.command[:1] == ["--"] else a.command
    if a.raw is None and not command:
        ap.error("give a training command after --, or --raw FILE")
    raw = a.raw.read_text() if a.raw else record(command, a.start, a.seconds, a.rate, a.native, a.stop)
    result = split(raw)
    if result["samples"] == 0:
        raise SystemExit("no samples: was the process readable (ptrace), and did it run for --seconds?")
    result.update(command=" ".join(command) if command else None, start_s=a.start, seconds=a.seconds,
                  rate_hz=a.rate, stop=a.stop, load_average=[round(x, 2) for x in os.getloadavg()],
                  date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), label=a.label or " ".join(command))
    print(table(result, result["native_frames"]))
    if a.json:
        write_json(a.json, result, a.machine)
        print(f"wrote {a.json}")
    return 0


def write_json(path: Path, profile: dict, machine: str | None) -> None:
    """Put ``profile`` into the docs/results file at ``path`` (made if missing)."""
    doc = json.loads(path.read_text()) if path.exists() else {
        "title": "Where a training run's wall time goes (py-spy samples of the trainer's process)",
        "command": [], "seeds": None, "wall_time": None, "decisions": None, "machine": machine, "date": None,
        "notes": ["Each profile: python benchmarks/profile_split.py ... -- COMMAND (its command line is the "
                  "profile's); the shares are of py-spy's samples of the trainer's process over the sampled "
                  "seconds; the load average is read when sampling ends and includes the profiled run's own "
                  "threads (about 2 with nothing else running).",
                  "seeds: those of the profiled runs (in each command line); wall_time: the seconds sampled; "
                  "decisions: not counted by the profiler."],
        "data": {"profiles": []}}
    profiles = [p for p in doc["data"]["profiles"] if p["label"] != profile["label"]] + [profile]
    doc["data"]["profiles"] = profiles
    doc["command"] = [f"python benchmarks/profile_split.py{' --native' if p['native_frames'] else ''} "
                      f"--start {p['start_s']:g} --seconds {p['seconds']:g}{' --stop' if p.get('stop') else ''} -- "
                      f"{p['command']}" for p in profiles]
    doc["date"] = profile["date"]
    doc["machine"] = machine or doc["machine"]
    path.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
