"""Accuracy of the MuJoCo plant against the reference ODE (12)-(30), next to its speed.

    .venv/bin/python benchmarks/accuracy.py [--quick] [--no-plot]

Prints a markdown table: for each open-loop command sequence (``small``: +-5 % sinusoids about
hover; ``large``: rpm_min <-> rpm_max bang-bang, see validation), each pairing of a
MuJoCo motor model with an ODE motor model, and each timestep/integrator, the max position,
attitude, body-rate and rotor-RPM error over 2 s, and the throughput of a BatchSimulator with
that setting (control steps of Ts = 5 ms per second; for N = 1024, drone-steps per second),
all measured in this run.

It also writes docs/img/motor_lag.png: one rotor's response to a 1500 -> 9000 RPM and a
9000 -> 1500 RPM step under the paper's lag (30) (closed form), under motor_model='rpm' and
under motor_model='thrust', and prints the largest deviation of each from (30).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))   # the ODE oracle and its comparison
import reference_ode  # noqa: E402
from quad_mj.sim.airframe import Airframe  # noqa: E402
from quad_mj.sim.physics import CONTROL_PERIOD, BatchSimulator, Simulator  # noqa: E402
from validation import attitude_error, large_sequence, run_mujoco, small_sequence  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

# (motor_model, timestep, integrator); motor_model='rpm' needs Euler (its exact filter update).
SETTINGS = [
    ("rpm", 0.005, "Euler"), ("rpm", 0.0025, "Euler"), ("rpm", 0.001, "Euler"),
    ("thrust", 0.005, "Euler"), ("thrust", 0.0025, "Euler"), ("thrust", 0.001, "Euler"),
    ("thrust", 0.005, "RK4"), ("thrust", 0.005, "implicitfast"),
]
# MuJoCo motor model -> the ODE motor models it is compared with
PAIRINGS = {"rpm": ("rpm",), "thrust": ("thrust", "rpm")}


def errors(mj: dict, ref: dict) -> dict[str, float]:
    return {
        "pos": float(np.abs(mj["position"] - ref["position"]).max()),
        "att": math.degrees(float(attitude_error(ref["euler"], mj["quaternion"]).max())),
        "rate": float(np.abs(mj["body_rates"] - ref["body_rates"]).max()),
        "rpm": float(np.abs(mj["rotor_rpm"] - ref["rotor_rpm"]).max()),
    }


def throughputs(af: Airframe, settings, sizes=(1, 1024), repeats: int = 5,
                seconds: float = 0.5) -> dict:
    """Median control steps/s (x N drones) of BatchSimulator.step_rpm for each setting and N.

    All simulators are built and warmed up first; the timed blocks then go round-robin over the
    settings, ``repeats`` times, so that a slow spell of the machine hits every setting alike.
    """
    rng = np.random.default_rng(0)
    sims = {}
    for setting in settings:
        for n in sizes:
            motor_model, timestep, integrator = setting
            sim = BatchSimulator(af, n, timestep=timestep, integrator=integrator,
                                 motor_model=motor_model)
            cmd = af.hover_rpm * (1.0 + 0.01 * rng.standard_normal((n, 4)))
            t0 = time.perf_counter()
            k = 0
            while k < 10 or time.perf_counter() - t0 < 0.1:      # warm-up, and a time per call
                sim.step_rpm(cmd)
                k += 1
            calls = max(1, int(seconds / ((time.perf_counter() - t0) / k)))
            sims[(setting, n)] = (sim, cmd, calls, [])
    for _ in range(repeats):
        for (setting, n), (sim, cmd, calls, rates) in sims.items():
            sim.reset()
            t0 = time.perf_counter()
            for _ in range(calls):
                sim.step_rpm(cmd)
            rates.append(calls * n / (time.perf_counter() - t0))
    return {key: statistics.median(v[3]) for key, v in sims.items()}


def accuracy_table(af: Airframe, quick: bool) -> str:
    sequences = {"small": small_sequence(af), "large": large_sequence(af)}
    refs = {(name, motor): reference_ode.simulate(cmds, af, motor=motor)
            for name, cmds in sequences.items() for motor in ("rpm", "thrust")}
    repeats, seconds = (3, 0.15) if quick else (7, 0.5)
    rates = throughputs(af, SETTINGS, (1, 1024), repeats, seconds)
    speed = {setting: (rates[(setting, 1)], rates[(setting, 1024)]) for setting in SETTINGS}
    lines = [
        "| sequence | MuJoCo model vs ODE | timestep | integrator | max pos err [m] | "
        "max att err [deg] | max rate err [rad/s] | max RPM err | steps/s, N=1 | "
        "drone-steps/s, N=1024 |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, cmds in sequences.items():
        for motor_model, timestep, integrator in SETTINGS:
            mj = run_mujoco(cmds, af, motor_model=motor_model, timestep=timestep,
                            integrator=integrator)
            for ode in PAIRINGS[motor_model]:
                e = errors(mj, refs[(name, ode)])
                s1, s1024 = speed[(motor_model, timestep, integrator)]
                lines.append(
                    f"| {name} | {motor_model} vs {ode} | {timestep * 1e3:g} ms | {integrator} | "
                    f"{e['pos']:.4f} | {e['att']:.3f} | {e['rate']:.4f} | {e['rpm']:.3g} | "
                    f"{s1:,.0f} | {s1024:,.0f} |")
    travel = {n: float(np.linalg.norm(refs[(n, 'rpm')]['position'][-1]
                                      - refs[(n, 'rpm')]['position'][0])) for n in sequences}
    note = (f"\n\n2 s open loop, errors sampled every Ts = 5 ms; the ODE (RPM lag) travels "
            f"{travel['small']:.1f} m (small) and {travel['large']:.1f} m (large). "
            "steps/s: control periods Ts per second (each holds 5 ms / timestep physics steps), "
            f"median of {repeats} round-robin repeats; N=1024 counts drone-steps.")
    return "\n".join(lines) + note


def step_response(af: Airframe, motor_model: str, w0: float, w1: float, seconds: float):
    sim = Simulator(af, motor_model=motor_model)
    sim.reset(rotor_rpm=[w0] * 4)
    rpm = [sim.state().rotor_rpm[0]]
    for _ in range(int(round(seconds / CONTROL_PERIOD))):
        sim.step_rpm([w1] * 4)
        rpm.append(sim.state().rotor_rpm[0])
    return np.array(rpm)


def motor_lag_figure(af: Airframe, path: Path) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seconds = 0.5
    tau = af.motor_time_constant
    t = np.arange(int(round(seconds / CONTROL_PERIOD)) + 1) * CONTROL_PERIOD
    tf = np.linspace(0.0, seconds, 1001)
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    report = []
    for col, (w0, w1) in enumerate([(af.rpm_min, af.rpm_max), (af.rpm_max, af.rpm_min)]):
        exact = w1 + (w0 - w1) * np.exp(-t / tau)                    # (30), closed form
        exact_f = w1 + (w0 - w1) * np.exp(-tf / tau)
        rpm_model = step_response(af, "rpm", w0, w1, seconds)
        thrust_model = step_response(af, "thrust", w0, w1, seconds)
        for row, (to_y, unit) in enumerate([(lambda w: w, "rotor speed [RPM]"),
                                            (lambda w: af.ct * w**2, "rotor thrust [N]")]):
            ax = axes[row, col]
            ax.plot(tf, to_y(exact_f), "k-", lw=2.5, label="(30): Tm w' = w_cmd - w (exact)")
            ax.plot(t, to_y(rpm_model), "o", ms=3, color="tab:blue",
                    label="MuJoCo motor_model='rpm'")
            ax.plot(t, to_y(thrust_model), "--", lw=1.8, color="tab:orange",
                    label="MuJoCo motor_model='thrust' (Tm f' = ct w_cmd^2 - f)")
            ax.axvline(tau, color="gray", lw=0.8, ls=":")
            ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
            if row == 1:
                ax.set_xlabel("time after the step [s]")
        axes[0, col].set_title(f"step {w0:.0f} -> {w1:.0f} RPM (Tm = {tau * 1e3:.0f} ms)")
        d_rpm_model = np.abs(rpm_model - exact).max()
        d_thrust_model = np.abs(thrust_model - exact).max()
        d_thrust_n = np.abs(af.ct * thrust_model**2 - af.ct * exact**2).max()
        i = int(np.argmax(np.abs(thrust_model - exact)))
        report.append(
            f"| {w0:.0f} -> {w1:.0f} | {d_rpm_model:.2g} RPM | {d_thrust_model:.0f} RPM "
            f"({100 * d_thrust_model / abs(w1 - w0):.1f} % of the step) at t = {t[i] * 1e3:.0f} ms | "
            f"{d_thrust_n:.2f} N ({100 * d_thrust_n / abs(af.ct * (w1**2 - w0**2)):.1f} % of the step) |")
    axes[0, 0].legend(loc="lower right", fontsize=8)
    fig.suptitle("One rotor's response to a large RPM step: the paper's lag (30) vs the two "
                 "MuJoCo motor models (5 ms Euler)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    head = ("| step | max dev. of 'rpm' model from (30) | max dev. of 'thrust' model from (30), RPM "
            "| same, thrust |\n|---|---:|---:|---:|")
    return head + "\n" + "\n".join(report) + f"\n\nwrote {path.relative_to(ROOT)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter timing runs")
    parser.add_argument("--no-plot", action="store_true", help="skip docs/img/motor_lag.png")
    args = parser.parse_args()
    af = Airframe()
    print(f"# quad_mj accuracy vs the reference ODE (mujoco {__import__('mujoco').__version__}, "
          f"{os.cpu_count()} CPUs)\n")
    print(accuracy_table(af, args.quick))
    if not args.no_plot:
        print("\n## Motor lag: one rotor, large steps\n")
        print(motor_lag_figure(af, ROOT / "docs" / "img" / "motor_lag.png"))


if __name__ == "__main__":
    main()
