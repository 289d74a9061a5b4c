"""`gearctl run` cold: wall and CPU time, per stage, compiles and output size.

Runs ``gearctl run -q`` (default configuration, or CONFIG) in a fresh process with an empty
compiled-code and result cache (a private temporary ``GEARCTL_CACHE_DIR``), then prints the
whole-process wall and CPU time (the child's user + system time, gcc included), the wall time of
every stage (``summary.json`` ``timings_s``), the number of compiled libraries by kind, and the
size of the output directory by kind of file. ``--warm`` runs it a second time on the filled
cache. On a shared machine compare CPU times (the wall time depends on the load).

    python benchmarks/bench_run.py                 # the default run
    python benchmarks/bench_run.py --quick         # smoke test: gearctl run --quick --only geometry
    python benchmarks/bench_run.py case2 --warm    # a shipped example, cold then warm
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


#: The target of issue 17.5 for the cold default run on 2 cores [s].
TARGET_S = 25.0


def _one(config: str | None, quick: bool, cache: Path, out: Path) -> dict:
    cmd = [sys.executable, "-m", "gearctl", "run", "-q", "--out", str(out)]
    if config:
        cmd.insert(4, config)
    if quick:
        cmd += ["--quick", "--only", "geometry"]
    env = {**os.environ, "GEARCTL_CACHE_DIR": str(cache), "GEARCTL_QUIET": "1"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"gearctl run failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    summary = json.loads((out / "summary.json").read_text())
    libs = Counter(re.sub(r"_\d+(x\d+)?$", "", p.stem[3:]) for p in (cache / "codegen").rglob("*.so"))
    files: Counter = Counter()
    for p in out.rglob("*"):
        if p.is_file():
            files[p.parent.name if p.parent != out else p.suffix] += p.stat().st_size
    return {"wall": wall, "cpu": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "stages": summary.get("timings_s", {}), "libs": libs, "files": files, "size": _size(out),
            "verdict": (summary.get("verdict") or {}).get("headline", "")}


def _show(label: str, r: dict) -> None:
    print(f"{label}: wall {r['wall']:.1f} s, CPU {r['cpu']:.1f} s (user + system, gcc included)")
    for name, t in r["stages"].items():
        print(f"    stage {name:<12} {t:8.2f} s wall")
    n = sum(r["libs"].values())
    print(f"    compiled libraries: {n} ({', '.join(f'{k} {v}' for k, v in sorted(r['libs'].items()))})")
    print(f"    output: {r['size'] / 1e6:.1f} MB ("
          + ", ".join(f"{k or 'other'} {v / 1e6:.1f} MB" for k, v in r["files"].most_common(4)) + ")")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", help="TOML file or shipped example (default: built-in)")
    parser.add_argument("--quick", action="store_true",
                        help="smoke test: gearctl run --quick --only geometry")
    parser.add_argument("--warm", action="store_true", help="run again on the filled cache")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        cache = Path(tmp) / "cache"
        cold = _one(args.config, args.quick, cache, Path(tmp) / "out-cold")
        _show("cold", cold)
        if args.warm:
            _show("warm", _one(args.config, args.quick, cache, Path(tmp) / "out-warm"))
        print(f"verdict: {cold['verdict'][:300]}")
        print(f"cold: wall / {TARGET_S:g} s target {cold['wall'] / TARGET_S:.2f}x; "
              f"CPU / 2 cores / target {cold['cpu'] / 2 / TARGET_S:.2f}x")


if __name__ == "__main__":
    main()
