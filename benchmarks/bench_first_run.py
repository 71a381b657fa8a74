"""The cost of the first use: `fieldplan example` with an empty numba cache, then again with
the cache it wrote, side by side in one run, and whether anything was printed to stderr.

numba compiles the footprint kernels (and, for simulate and evaluate, the closed loop) on first
use and caches them beside the modules, or, when the install is read-only, in the user's cache
folder (~/.cache/numba). Here the cache is pointed at a fresh folder (NUMBA_CACHE_DIR), so the
first run compiles everything it needs, as after a fresh install.
Run: python benchmarks/bench_first_run.py [small|foulum]
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(args, env, cwd):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, str(ROOT / "cli.py"), *args], env=env, cwd=cwd, capture_output=True, text=True)
    return time.perf_counter() - t0, p


def main(field="small"):
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba-cache"))
        cold, p1 = run(["example", "--field", field, "-q", "-o", os.path.join(tmp, "a")], env, tmp)
        warm, p2 = run(["example", "--field", field, "-q", "-o", os.path.join(tmp, "b")], env, tmp)
        cached = sum(1 for _ in Path(tmp, "numba-cache").rglob("*.nbi"))
    for p in (p1, p2):
        if p.returncode != 0:
            sys.exit(f"fieldplan failed: {p.stderr.strip()}")
    print(f"fieldplan example --field {field}, empty numba cache   {cold:6.1f} s  (target <= 20 s)")
    print(f"fieldplan example --field {field}, cache it wrote      {warm:6.1f} s")
    print(f"first use costs                                {cold - warm:6.1f} s  ({cold / warm:.2f}x)")
    print(f"compiled functions cached                      {cached}")
    print(f"stderr of the two runs                         {(p1.stderr + p2.stderr).strip() or 'empty'}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
