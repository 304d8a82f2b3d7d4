"""``quad-mj eval``: a policy (the baseline controller or a checkpoint) flown on a suite.

    quad-mj eval policy=pid task=pitch episodes=5 seed=0 start=0,0,0 horizon=20 out=DIR
    quad-mj eval checkpoint=RUN_DIR task=goal3d episodes=100 seed=777 out=DIR
    quad-mj eval checkpoint=RUN_DIR suite=robust out=DIR
    quad-mj eval checkpoint=RUN_DIR airframe=crazyflie_foerster out=DIR

A trained policy flies its run's airframe; ``airframe=NAME`` flies it on another plant. What
stays the policy's: its network, its observation (rotor speeds scaled by its airframe's hover
speed), its decision period, and its controller: the action scaling (hover thrust, torque scale)
and the Action2RPM mixer of the airframe it was trained on, as the firmware it is exported with
would. What is the plant's: mass, inertia, arm, rotor coefficients, motor lag and speed limits,
spin, and the sim-to-real conditions drawn around them (in proportion to it).
"""

from __future__ import annotations

from pathlib import Path

from quad_mj.cli.args import Option, Spec, UsageError
from quad_mj.eval.evaluation import POLICY_NAMES, SUITES
from quad_mj.sim.airframe import AIRFRAMES
from quad_mj.tasks.task import TASKS

from quad_mj.rl.evaluate import ROBUST_SEED

SPEC = Spec(
    "eval", "Fly a policy (the baseline controller, or a trained run's best policy) and report the paper's "
            "Table II metrics; writes metrics.json and one .rrd recording per flight.",
    options=(
        Option("checkpoint", "a quad-mj train run directory: fly its best policy"),
        Option("policy", "a built-in policy instead of a checkpoint (the cascaded baseline controller)",
               choices=POLICY_NAMES),
        Option("task", "the task", choices=tuple(TASKS),
               default_text="the run's (checkpoint), goal3d (suite=robust), else hover"),
        Option("suite", "nominal: the task as it is; robust: the held-out robustness suite "
                        "(perturbed plants, noise, latency, wind)", default="nominal", choices=SUITES),
        Option("episodes", "flights", kind=int, minimum=1, default_text="5 (100 with suite=robust)"),
        Option("seed", "the seed of the starts, goals and conditions", kind=int, minimum=0,
               default_text=f"0 ({ROBUST_SEED} with suite=robust)"),
        Option("start", "a fixed start position x,y,z [m] instead of the task's sampler"),
        Option("horizon", "flight length [s]", kind=float, minimum=0.0, default_text="the task's"),
        Option("out", "the output directory", default_text="eval_TASK"),
        Option("record", "write one .rrd per flight", default="true", choices=("true", "false")),
        Option("alpha_thrust", "built-in policies: the thrust channel spans hover x (1 +- this)", kind=float,
               default_text="the task's"),
        Option("airframe", "the plant to fly: a trained policy keeps its network, action scaling and mixer "
                           "(its run's airframe) and flies this one; a built-in policy is tuned to it",
               choices=tuple(AIRFRAMES), default_text="the run's (checkpoint), else table1"),
    ),
    examples=("quad-mj eval policy=pid task=pitch start=0,0,0 horizon=20 out=eval_pid",
              "quad-mj eval checkpoint=runs/ppo_goal3d_fast3d_s0 episodes=100 seed=777 out=eval_ppo",
              "quad-mj eval checkpoint=runs/ppo_goal3d_fast3d_s0 suite=robust out=eval_robust",
              "quad-mj eval checkpoint=runs/cf_robust_s0 airframe=crazyflie_foerster suite=robust out=eval_cf2x"),
)


def main(args: list[str]) -> int:
    """``quad-mj eval``: Table II metrics, metrics.json and one .rrd per flight under ``out``."""
    from quad_mj.eval.evaluation import evaluate, make_policy, parse_start, suite_task
    from quad_mj.eval.metrics import format_table
    from quad_mj.rl.checkpoint import load_policy, run_airframe, run_motor_model, run_task
    from quad_mj.sim.airframe import get_airframe
    from quad_mj.tasks.task import get_task

    p = SPEC.parse(args)
    checkpoint = p["checkpoint"]
    if not checkpoint and not p["policy"]:
        raise UsageError("give policy=pid (the baseline controller) or checkpoint=RUN_DIR")
    suite = p["suite"]
    robust = suite == "robust"
    episodes = p["episodes"] if "episodes" in p.given else (100 if robust else 5)
    seed = p["seed"] if "seed" in p.given else (ROBUST_SEED if robust else 0)
    if checkpoint and "alpha_thrust" in p.given:
        raise UsageError("alpha_thrust= applies to built-in policies; a trained policy keeps its run's")
    controller, motor_model = None, "rpm"
    if checkpoint:   # the task the run trained on: its observation, action repeat, variants, airframe
        task = suite_task(run_task(checkpoint, p["task"] or ("goal3d" if robust else None)), suite)
        airframe = run_airframe(checkpoint)
        motor_model = run_motor_model(checkpoint)   # the run's plant
        policy, reset = load_policy(checkpoint, task), None
        if p["airframe"] is not None and get_airframe(p["airframe"]) != airframe:
            controller, airframe = airframe, get_airframe(p["airframe"])   # the policy's controller, another plant
            if motor_model == "command" and airframe.thrust_curve is None:
                raise UsageError(f"airframe={p['airframe']}: the run trained on env.motor_model=command (the lag on "
                                 "the normalized motor command through its airframe's thrust curve), and "
                                 f"{p['airframe']} has no identified thrust curve to fly that model on; give an "
                                 "airframe that has one (crazyflie)")
            print(f"quad-mj eval: the policy flies the {p['airframe']} airframe with its own action scaling and mixer")
    else:
        airframe = get_airframe(p["airframe"])
        task = suite_task(get_task(p["task"] or ("goal3d" if robust else "hover")), suite)
        if p["airframe"] not in (None, "table1"):
            task = task.for_airframe(airframe)
        if p["alpha_thrust"] is not None:         # a built-in policy may fly a wider thrust channel
            task = task.with_options(alpha_thrust=p["alpha_thrust"])
        policy, reset = make_policy(p["policy"], task, airframe)
    out = p["out"] or f"eval_{task.name}"
    result = evaluate(policy, task, episodes, out=out, record=p["record"] == "true",
                      seed=seed, start=parse_start(p["start"]), horizon=p["horizon"], reset_policy=reset,
                      airframe=airframe, controller_airframe=controller, motor_model=motor_model)
    print(format_table(result["aggregate"]))
    for name, bins in result.get("breakdown", {}).items():
        print(f"  {name}: " + "; ".join(f"{label}: {b['success_rate']:.0%} held, {b['crash_rate']:.0%} crashed "
                                        f"({b['flights']})" for label, b in bins.items()))
    print(f"wrote {Path(out) / 'metrics.json'}")
    for path in result.get("recordings", []):
        print(f"wrote {path}")
    return 0
