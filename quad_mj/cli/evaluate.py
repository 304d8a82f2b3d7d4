"""``quad-mj eval``: a policy (the baseline controller or a checkpoint) flown on a suite.

    quad-mj eval policy=pid task=pitch episodes=5 seed=0 start=0,0,0 horizon=20 out=DIR
    quad-mj eval checkpoint=RUN_DIR task=goal3d episodes=100 seed=777 out=DIR
    quad-mj eval checkpoint=RUN_DIR suite=robust out=DIR
"""

from __future__ import annotations

from pathlib import Path

from quad_mj.cli.args import parse_overrides
from quad_mj.eval.evaluation import evaluate, make_policy, parse_start, suite_task
from quad_mj.eval.metrics import format_table
from quad_mj.rl.checkpoint import load_policy, run_airframe, run_task
from quad_mj.rl.evaluate import ROBUST_SEED
from quad_mj.sim.airframe import get_airframe
from quad_mj.tasks.task import get_task

EVAL_OPTIONS = ("policy", "checkpoint", "task", "episodes", "seed", "start", "horizon", "out", "record", "suite",
                "alpha_thrust", "airframe")


def _int_option(pairs: dict, key: str, default: int, minimum: int) -> int:
    raw = pairs.get(key, default)
    try:
        value = int(raw)
    except (TypeError, ValueError):
        raise ValueError(f"{key} must be an integer, got {raw!r}") from None
    if value < minimum:
        raise ValueError(f"{key} must be at least {minimum}, got {value}")
    return value


def main(args: list[str]) -> int:
    """``quad-mj eval``: Table II metrics, metrics.json and one .rrd per flight under ``out``."""
    pairs, rest = parse_overrides(args)
    unknown = set(pairs) - set(EVAL_OPTIONS)
    if unknown or rest:
        raise ValueError(f"unknown eval option(s) {sorted(unknown) + rest}; known: {sorted(EVAL_OPTIONS)}")
    checkpoint = pairs.get("checkpoint")
    if not checkpoint and "policy" not in pairs:
        raise ValueError("give policy=pid (the baseline controller) or checkpoint=RUN_DIR")
    suite = pairs.get("suite", "nominal")
    robust = suite == "robust"
    episodes = _int_option(pairs, "episodes", 100 if robust else 5, 1)
    seed = _int_option(pairs, "seed", ROBUST_SEED if robust else 0, 0)
    if checkpoint and ("alpha_thrust" in pairs or "airframe" in pairs):
        raise ValueError("alpha_thrust= and airframe= apply to built-in policies; a trained policy keeps its run's")
    if checkpoint:   # the task the run trained on: its observation, action repeat, variants, airframe
        task = suite_task(run_task(checkpoint, pairs.get("task") or ("goal3d" if robust else None)), suite)
        airframe = run_airframe(checkpoint)
        policy, reset = load_policy(checkpoint, task), None
    else:
        airframe = get_airframe(pairs.get("airframe"))
        task = suite_task(get_task(pairs.get("task") or ("goal3d" if robust else "hover")), suite)
        if "airframe" in pairs and pairs["airframe"] != "table1":
            task = task.for_airframe(airframe)
        if "alpha_thrust" in pairs:                # a built-in policy may fly a wider thrust channel
            task = task.with_options(alpha_thrust=float(pairs["alpha_thrust"]))
        policy, reset = make_policy(pairs["policy"], task, airframe)
    out = pairs.get("out", f"eval_{task.name}")
    result = evaluate(policy, task, episodes, out=out, record=pairs.get("record", "true").lower() != "false",
                      seed=seed, start=parse_start(pairs.get("start")),
                      horizon=float(pairs["horizon"]) if "horizon" in pairs else None, reset_policy=reset,
                      airframe=airframe)
    print(format_table(result["aggregate"]))
    for name, bins in result.get("breakdown", {}).items():
        print(f"  {name}: " + "; ".join(f"{label}: {b['success_rate']:.0%} held, {b['crash_rate']:.0%} crashed "
                                        f"({b['flights']})" for label, b in bins.items()))
    print(f"wrote {Path(out) / 'metrics.json'}")
    for p in result.get("recordings", []):
        print(f"wrote {p}")
    return 0
