"""``quad-mj crosscheck``: a trained Crazyflie policy flown in an independent simulator (L2F).

    quad-mj crosscheck checkpoint=RUN_DIR sim=l2f episodes=100 out=DIR
    quad-mj crosscheck policy=pid airframe=crazyflie episodes=20 dt=0.005 out=DIR
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from quad_mj.cli.args import Option, Spec, UsageError
from quad_mj.eval.crosscheck import SIMULATORS, START_MOTORS
from quad_mj.eval.evaluation import POLICY_NAMES
from quad_mj.sim.airframe import CRAZYFLIE_AIRFRAMES
from quad_mj.tasks.task import TASKS

SPEC = Spec(
    "crosscheck", "Fly a Crazyflie policy in an independent simulator, L2F's Crazyflie (rl-tools' learning "
                  "to fly), from L2F's own initial states to the origin; the metrics of quad-mj eval, "
                  "metrics.json, flights.csv and one .rrd per flight.",
    options=(
        Option("checkpoint", "a quad-mj train run directory (a Crazyflie airframe): fly its best policy"),
        Option("policy", "a built-in policy instead of a checkpoint (the cascaded baseline controller)",
               choices=POLICY_NAMES),
        Option("sim", "the independent simulator", default="l2f", choices=SIMULATORS),
        Option("episodes", "flights", kind=int, minimum=1, default=100),
        Option("seed", "the seed of L2F's initial-state sampler", kind=int, minimum=0, default=0),
        Option("horizon", "flight length [s]", kind=float, minimum=0.0, default_text="the task's (10 s)"),
        Option("dt", "L2F's integration step [s]; the decision period must be a whole number of steps",
               kind=float, minimum=0.0, default_text="L2F's own (0.01), or 0.005 where that does not divide the decision period and latency"),
        Option("start_motors", "the motor states at the start: l2f, L2F's sampler's (uniform in [0, 0.5] of "
                               "the command range, each motor on its own); hover, all at the hover command, as "
                               "quad_mj's episodes start", default="l2f", choices=START_MOTORS),
        Option("compare", "also fly the same starts in quad_mj's own simulator", default="true",
               choices=("true", "false")),
        Option("out", "the output directory", default="crosscheck_l2f"),
        Option("record", "write one .rrd per flight", default="true", choices=("true", "false")),
        Option("task", "built-in policies: the task", choices=tuple(TASKS), default_text="goal3d"),
        Option("airframe", "built-in policies: the airframe the policy flies", choices=CRAZYFLIE_AIRFRAMES,
               default="crazyflie"),
    ),
    examples=("quad-mj crosscheck checkpoint=runs/cf_ppo sim=l2f episodes=100 out=crosscheck_cf",
              "quad-mj crosscheck policy=pid airframe=crazyflie episodes=20 dt=0.005 out=crosscheck_pid",
              "quad-mj crosscheck checkpoint=runs/cf_ppo start_motors=hover record=false out=crosscheck_cf_hover"),
)


def main(args: list[str]) -> int:
    """``quad-mj crosscheck``: the flights in L2F, their metrics, metrics.json, flights.csv and the .rrd files."""
    from quad_mj.eval.crosscheck import SimulatorMissing, check_simulator, crazyflie_name, crosscheck
    from quad_mj.eval.evaluation import make_policy
    from quad_mj.eval.metrics import format_table
    from quad_mj.tasks.task import get_task

    p = SPEC.parse(args)
    checkpoint = p["checkpoint"]
    if bool(checkpoint) == bool(p["policy"]):
        raise UsageError("give checkpoint=RUN_DIR (a trained Crazyflie policy) or policy=pid, not both")
    if checkpoint and ({"task", "airframe"} & p.given):
        raise UsageError("task= and airframe= apply to built-in policies; a trained policy keeps its run's")
    sim = check_simulator(p["sim"])
    if checkpoint:
        from quad_mj.rl.checkpoint import load_policy, run_config, run_motor_model, run_task

        airframe = (run_config(checkpoint).get("env") or {}).get("airframe") or "table1"
        crazyflie_name(airframe)                  # refused before anything is loaded
        task, motor_model = run_task(checkpoint), run_motor_model(checkpoint)
        policy, reset = None, None
    else:
        from quad_mj.sim.airframe import get_airframe

        airframe = p["airframe"]
        task = get_task(p["task"] or "goal3d").for_airframe(get_airframe(airframe))
        policy, reset = make_policy(p["policy"], task, get_airframe(airframe))
        motor_model = "rpm"
    try:
        from quad_mj.eval.crosscheck import import_l2f

        import_l2f()
    except SimulatorMissing as err:
        print(f"quad-mj crosscheck: error: {err}", file=sys.stderr)
        return 2
    if checkpoint:
        policy = load_policy(checkpoint, task)

    out = Path(p["out"])
    started, shown = time.monotonic(), [-1]

    def progress(t: float, horizon: float) -> None:
        tenth = int(10 * t / horizon + 1e-9)
        if tenth > shown[0]:
            shown[0] = tenth
            print(f"  {t:5.2f} / {horizon:.2f} s flown ({time.monotonic() - started:.1f} s)", flush=True)

    print(f"quad-mj crosscheck: {p['episodes']} flights of {checkpoint or p['policy']} ({task.name}, {airframe}) "
          f"in {sim}, seed {p['seed']}", flush=True)
    result = crosscheck(policy, task, airframe, p["episodes"], sim=sim, out=out, record=p["record"] == "true",
                        seed=p["seed"], horizon=p["horizon"], dt=p["dt"], start_motors=p["start_motors"],
                        compare=p["compare"] == "true", reset_policy=reset, progress=progress,
                        motor_model=motor_model)
    setup, agg = result["crosscheck"], result["aggregate"]
    print(f"L2F step {setup['dt'] * 1e3:g} ms, a decision every {setup['steps_per_decision']} steps "
          f"({setup['decision_period'] * 1e3:g} ms), latency {setup['latency_steps']} steps, "
          f"hover command u = {setup['hover_command']:.3f}, goal at the origin")
    same = result.get("quad_mj", {}).get("aggregate")
    print(format_table(agg, reference=same, names=("L2F", "quad_mj, same starts")))
    for label, a in (("L2F", agg), ("quad_mj, same starts", same)):
        if a is not None:
            print(f"{label}: {a['success_rate']:.0%} held, {a['crash_rate']:.0%} crashed, final error median "
                  f"{a['final_error_median']:.3f} m (max {a['final_error_max']:.3f} m)")
    if same is not None:
        print(f"the same outcome in both simulators: {result['quad_mj']['same_outcome_rate']:.0%} of the starts")
    print(f"wrote {out / 'metrics.json'}")
    print(f"wrote {out / 'flights.csv'}")
    for path in result.get("recordings", []):
        print(f"wrote {path}")
    return 0
