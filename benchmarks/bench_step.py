"""What one closed-loop step costs: the law (fieldplan.controller.law_kernels.command) and the
plant's RK4 step (fieldplan.controller.plant_kernels.rk4, through the actuator limits), each
timed over the states of a recorded run, for the paper's pair and for the controller that
chooses its pair, beside the whole compiled loop (simulate_batch) per step.

The states are those of a 30 s run (a 1 m radius half turn between two 15 m straights, the
uncertain plant): every step's chart-free state, reference sample and the pair of the command
before. Each kernel runs over all of them ROUNDS times, the kernels in turn; the figure is the
least over rounds (as timeit) in nanoseconds a step, with the largest difference of the
commands from those the stepped run recorded (the same law). A version whose state is the
paper's chart has none of these kernels: bench_simulate.py --baseline times the whole loop
against it.

Run: python benchmarks/bench_step.py [ROUNDS] [--baseline=SITE] [--profile]
(--baseline=SITE: also measure the fieldplan installed in SITE, pip install --target SITE, in
turn with this one in a child process, and print the ratios)
(--profile writes bench_step.prof of the whole run, for python -m pstats)
"""

import cProfile
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from fieldplan import controller as C
from fieldplan.controller.closed_loop import initial_state, reference_tables
from fieldplan.controller.control import pack_controller
from fieldplan.controller.dynamics import pack_robot
from fieldplan.controller.layouts import Cmd
from fieldplan.controller.law_kernels import commands
from fieldplan.controller.loop_kernels import plant_step
from fieldplan.controller.plant_kernels import plant_inputs, plant_steps
from fieldplan.controller.references import CurveReference


#: The cost a step may have on this machine, the law's and the plant's (ns).
TARGET_NS = {"law": 390, "plant": 450}


def recorded(x0, tables, rp, cp, plant, dt):
    """One run stepped from Python with the compiled law and plant step (what
    fieldplan.controller.Tracker and the robot's loop do): the chart-free states (N,
    State.SIZE), the pairs of the commands before (N,) and the commands (N, Cmd.SIZE)."""
    xi, xd, xdd, steer = tables
    n = len(xi)
    st, prev, cmd = np.empty((n, len(x0))), np.full(n, -1, dtype=np.int64), np.empty((n, int(Cmd.SIZE)))
    x, nxt = np.array(x0, dtype=float), np.empty(len(x0))
    pp, sat = plant.packed(1)[0], bool(plant.saturate)
    for k in range(n):
        st[k] = x
        if k:
            prev[k] = int(cmd[k - 1, Cmd.PAIR])
        commands(st[k:k + 1], xi[k:k + 1], xd[k:k + 1], xdd[k:k + 1], steer[k:k + 1], prev[k:k + 1], rp, cp,
                 cmd[k:k + 1])
        plant_step(int(plant.kind), x, cmd[k], rp, sat, pp, rp, dt, 1, nxt)
        x[:] = nxt
    return st, prev, cmd


def measure(repeat):
    """The least cost over ``repeat`` rounds, in ns a step, of the law, the plant step and the
    whole loop, for each controller; the rounds take the kernels in turn (a slow spell of the
    machine falls on all of them). Returns {pair: {law, plant, loop, commands_diff,
    error_diff}}."""
    robot = C.RobotParams.default()
    ref = CurveReference(min_radius_m=1.0, turn_rad=np.pi, straight_m=15.0)
    rp, dt = pack_robot(robot), 0.01
    plant = C.UncertainPlant(robot, delta_g=np.array([[1.05, 0.99, 1.01]]))
    steps = int(round(ref.duration_s / dt))
    xi, xd, xdd, steer = (np.ascontiguousarray(a[0]) for a in reference_tables([ref], [ref.duration_s], 0, dt, steps))
    x0 = initial_state(ref, robot)
    kind, sat = int(plant.kind), bool(plant.saturate)
    batch = C.UncertainPlant(robot, delta_g=np.repeat(plant.delta_g, 100, axis=0))
    timed, out = {}, {}
    for pair in ("paper", "best"):
        ctl = C.FeedbackLinearizingController(robot, C.ControllerSpec(steering_pair=pair))
        cp = pack_controller(ctl)
        st, prev, truth = recorded(x0, (xi, xd, xdd, steer), rp, cp, plant, dt)
        cmd = np.empty_like(truth)
        commands(st, xi, xd, xdd, steer, prev, rp, cp, cmd)
        res = C.simulate(ref, robot, ctl, plant)
        out[pair] = {"commands_diff": float(np.nanmax(np.abs(cmd - truth))),
                     "error_diff": float(abs(res.max_position_error - np.hypot(*(xi[:, :2] - st[:, :2]).T).max()))}
        u, nxt = np.empty((steps, 8)), np.empty_like(st)
        pp = np.repeat(plant.packed(1), steps, axis=0)
        plant_inputs(kind, cmd, rp, sat, u)

        def law(st=st, prev=prev, cp=cp, cmd=cmd):
            commands(st, xi, xd, xdd, steer, prev, rp, cp, cmd)

        def step(st=st, u=u, pp=pp, nxt=nxt, cmd=cmd):
            plant_inputs(kind, cmd, rp, sat, u)
            plant_steps(kind, st, u, pp, rp, dt, 1, nxt)

        def loop(ctl=ctl):
            C.simulate_batch(ref, robot, ctl, batch)
        loop()
        timed[pair] = {"law": (law, steps), "plant": (step, steps), "loop": (loop, steps * 100)}
    least = {pair: {name: np.inf for name in kernels} for pair, kernels in timed.items()}
    for r in range(repeat):
        for pair, kernels in timed.items():
            for name, (fn, n) in kernels.items():
                if name == "loop" and r % 10:
                    continue                          # the loop is 100 runs long: every 10th round
                t0 = time.perf_counter_ns()
                fn()
                least[pair][name] = min(least[pair][name], (time.perf_counter_ns() - t0) / n)
    return {pair: {**least[pair], **out[pair]} for pair in timed}


def main(repeat=100, baseline=None, rounds=3):
    """Print the figures of this fieldplan and, with ``baseline`` (a folder holding another
    fieldplan installed with pip install --target), of that one measured in turn with it in a
    child process, ``rounds`` times each side, least of all."""
    sides = {"this": None} | ({"baseline": baseline} if baseline else {})
    best = {}
    for _ in range(rounds if baseline else 1):
        for side, path in sides.items():
            if path is None:
                got = measure(repeat)
            else:
                env = dict(os.environ, PYTHONPATH=path)
                text = subprocess.run([sys.executable, __file__, str(repeat), "--json"], env=env, check=True,
                                      capture_output=True, text=True, cwd=tempfile.gettempdir()).stdout
                got = json.loads(text.splitlines()[-1])
            for pair, figs in got.items():
                keep = best.setdefault((side, pair), figs)
                for name in ("law", "plant", "loop"):
                    keep[name] = min(keep[name], figs[name])
    print(f"3000 steps of a 30 s run (a 1 m radius half turn between two 15 m straights), least of "
          f"{repeat} rounds{f' x {rounds} on each side' if baseline else ''}, ns a step")
    print(f"{'fieldplan':<10}{'pair':<7}{'law':>7}{'plant':>7}{'loop':>7}   checks")
    for (side, pair), f in best.items():
        print(f"{side:<10}{pair:<7}{f['law']:7.0f}{f['plant']:7.0f}{f['loop']:7.0f}"
              f"   commands against the stepped run's {f['commands_diff']:.0e}, "
              f"its max error against simulate's {f['error_diff']:.0e} m")
    print(f"targets for either pair: law <= {TARGET_NS['law']} ns, plant <= {TARGET_NS['plant']} ns a step: "
          + ", ".join(f"{pair} {'met' if all(best[('this', pair)][k] <= v for k, v in TARGET_NS.items()) else 'not met'}"
                      for pair in ("paper", "best")))
    if baseline:
        for pair in ("paper", "best"):
            a, b = best[("this", pair)], best[("baseline", pair)]
            print(f"this / baseline, {pair}: law {a['law'] / b['law']:.2f}, plant {a['plant'] / b['plant']:.2f}, "
                  f"loop {a['loop'] / b['loop']:.2f}")


if __name__ == "__main__":
    flags = [a for a in sys.argv[1:] if a.startswith("--")]
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    rep = int(args[0]) if args else 100
    base = next((a.split("=", 1)[1] for a in flags if a.startswith("--baseline=")), None)
    if "--json" in flags:
        print(json.dumps(measure(rep)))
    elif "--profile" in flags:
        cProfile.run("main(rep, base)", "bench_step.prof")
        print("profile written to bench_step.prof (python -m pstats bench_step.prof)")
    else:
        main(rep, base)
