"""`fieldplan plan` of an example field started cold against the same command sent to a warm
server (`fieldplan serve`), in turn, in one run: the wall time of each whole command (its
start-up included) as min, median and max, the ratio pair by pair, and whether the two made
the same plan (trajectory.csv and map.png byte for byte, report.json but for its times).

Run: python benchmarks/bench_served.py [small|foulum] [--runs=N] [--profile]
(--profile: cProfile of the command run in a process forked from a warmed one, as the server
runs it, written to fieldplan.served.prof)
"""

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, str(ROOT / "cli.py")]


def _same_plan(a: Path, b: Path) -> bool:
    def report(d):
        r = json.loads((d / "report.json").read_text())
        r.pop("provenance")
        r["totals"].pop("planning_time_s")
        for leg in r["legs"]:
            leg.pop("planning_time_s")
            leg.pop("planning_time_breakdown_s")
        return r
    return all((a / n).read_bytes() == (b / n).read_bytes() for n in ("trajectory.csv", "map.png")) and \
        report(a) == report(b)


def profile(field, out="fieldplan.served.prof", top=25):
    import cProfile
    import pstats
    from fieldplan import cli, serving
    serving.warm_up()
    with tempfile.TemporaryDirectory() as tmp:
        pid = os.fork()
        if pid == 0:
            cProfile.runctx("cli.main(argv)", {"cli": cli}, {"argv": ["plan", field, "-o", tmp, "-q"]}, out)
            os._exit(0)
        os.waitpid(pid, 0)
    pstats.Stats(out).sort_stats("cumulative").print_stats(top)
    print(f"profile written to {out} (python -m pstats {out})")


def main(name="small", runs=10, prof=False):
    from fieldplan import fields
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        field = tmp / f"{name}.geojson"
        field.write_bytes(fields.example_path(name).read_bytes())
        if prof:
            profile(str(field))
            return
        sock = tmp / "fp.sock"
        t0 = time.perf_counter()
        server = subprocess.Popen([*CLI, "serve", str(sock)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        ready, _, _ = select.select([server.stdout], [], [], 300)
        if not ready or "serving at" not in server.stdout.readline():
            sys.exit("the server did not start")
        t_warm = time.perf_counter() - t0
        try:
            pairs, same = [], True
            for i in range(runs + 1):               # the first pair is a warm-up, not counted
                walls = []
                for label, pre in (("cold", []), ("served", ["--server", str(sock)])):
                    t = time.perf_counter()
                    p = subprocess.run([*CLI, *pre, "plan", str(field), "-o", str(tmp / label), "-q"],
                                       capture_output=True, text=True)
                    walls.append(time.perf_counter() - t)
                    if p.returncode != 0:
                        sys.exit(f"{label} run failed: {p.stderr.strip()}")
                if i:
                    pairs.append(walls)
                same = same and _same_plan(tmp / "cold", tmp / "served")
        finally:
            server.send_signal(signal.SIGTERM)
            server.wait(60)
    cold, served = np.array(pairs).T
    ratio = served / cold
    print(f"field {name}: fieldplan plan, {runs} runs of each in turn (after one pair not counted); "
          f"the server warm in {t_warm:.1f} s")
    print("| command | min (s) | median (s) | max (s) |")
    print("| --- | --- | --- | --- |")
    for label, w in (("cold", cold), ("sent to a warm server", served)):
        print(f"| {label} | {w.min():.2f} | {np.median(w):.2f} | {w.max():.2f} |")
    print(f"served / cold, pair by pair: median {np.median(ratio):.2f} (min {ratio.min():.2f}, max {ratio.max():.2f}); "
          f"the same plan: {'yes' if same else 'NO'} (target for the small field: at most 1.5 s)")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    n = [int(a.split("=", 1)[1]) for a in sys.argv[1:] if a.startswith("--runs=")]
    main(args[0] if args else "small", n[0] if n else 10, "--profile" in sys.argv)
