"""Command-line start-up and whole-process solve time, a baseline revision against the current tree.

Issue 14 asks for ``graphcal --help`` under 0.5 s and a whole-process
``graphcal solve`` on 12,000 poses at least 1 s faster than before. This
measures both, before and after, in one run, through the command line only
(the module layout inside ``graphcal`` is what changes):

- the baseline (``--baseline REV``, default ``3754ec6``) is extracted with
  ``git archive REV | tar -x`` into a temporary directory; ``--current PATH``
  (default: the repository this script lives in) or ``--current-rev REV``
  (a second archive: baseline against itself, to see the noise);
- every process is this interpreter (``sys.executable``) with
  ``PYTHONPATH=<tree root>`` and its cwd in a scratch directory of its own;
  which ``graphcal`` each tree's environment imports is checked first (see
  ``layout_outputs.Tree``: a ``-c`` bootstrap is used if the editable
  install would win);
- timed, whole process (start to exit, ``os.wait4``): wall time, and CPU
  time (user + sys of the child from its rusage):

  * ``python -m graphcal --help``;
  * ``python -c "import sys; sys.path.insert(0, ROOT); from graphcal.cli import main;
    sys.exit(main(['--help']))"``: what the ``graphcal`` console script
    (``graphcal.cli:main``, the same name in the new layout) does;
  * ``python -m graphcal solve DATASET --json out.json`` on a 12,000-pose
    simulated IRB140 (``simulate --robot irb140 --poses 12000 --errors
    thesis-5.2 --seed 1``, made once with the baseline tree);

- ``--rounds`` rounds (default 7), interleaved: each round runs every
  measurement for both trees, the tree that goes first alternating from
  round to round, so load from elsewhere hits both alike. One untimed
  warm-up of each first. Median and min over the rounds.
- For ``--help``: which heavy packages building the parser imports (a ``-c``
  snippet that calls ``graphcal.cli.build_parser()`` and looks in
  ``sys.modules``), and what each cost (the self times of the package's own
  modules, summed, in ``python -X importtime -m graphcal --help``, one run).

Run: ``python benchmarks/cli_startup.py [--baseline 3754ec6] [--current /work/main] [--rounds 7]``.
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from layout_outputs import HarnessError, Tree, baseline_and_current, tree_arguments, work_directory

HEAVY = ("gtsam", "pandas", "matplotlib", "scipy", "pyarrow", "numpy", "dask", "factors")
DATASET = "irb140_12k"
SIMULATE = ("simulate", DATASET, "--robot", "irb140", "--poses", "12000", "--errors", "thesis-5.2", "--seed", "1")

ENTRY = "import sys; sys.path.insert(0, {root!r}); from graphcal.cli import main; sys.exit(main(['--help']))"
MODULES = """import sys, io, contextlib
sys.path.insert(0, {root!r})
try:
    from graphcal.cli import build_parser
    how = "graphcal.cli.build_parser()"
    build_parser()
except ImportError:
    from graphcal.cli import main
    how = "graphcal.cli.main(['--help'])"
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            main(["--help"])
        except SystemExit:
            pass
print(how)
print(len(sys.modules))
for name in {heavy!r}:
    print(name, name in sys.modules)
"""


def timed(argv: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU (user + sys) time of one whole process, s."""
    with tempfile.TemporaryFile() as err:
        t = time.perf_counter()
        p = subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            err.seek(0)
            raise HarnessError(f"{' '.join(argv[:6])} ... in {cwd}: exit status {p.returncode}\n"
                               + err.read().decode(errors="replace")[-2000:])
    return wall, usage.ru_utime + usage.ru_stime


def heavy_modules(tree: Tree, cwd: Path) -> dict[str, str]:
    """For --help: per heavy package, 'no', or 'yes' and its own modules' import time."""
    code = MODULES.format(root=str(tree.root), heavy=HEAVY)
    r = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=tree.env, capture_output=True, text=True,
                       check=False)
    if r.returncode != 0:
        raise HarnessError(f"{tree.label}: building the parser failed:\n{r.stderr[-2000:]}")
    lines = r.stdout.splitlines()
    loaded = {ln.split()[0]: ln.split()[1] == "True" for ln in lines[2:]}
    it = subprocess.run([*tree.launcher[:1], "-X", "importtime", *tree.launcher[1:], "--help"], cwd=cwd,
                        env=tree.env, capture_output=True, text=True, check=False)
    own: dict[str, int] = dict.fromkeys(HEAVY, 0)  # us: self time of the package and its submodules
    for ln in it.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+\d+ \| *(\S+)$", ln)
        if m and m.group(2).split(".")[0] in own:
            own[m.group(2).split(".")[0]] += int(m.group(1))
    out = {"_how": lines[0], "_modules": lines[1]}
    for name in HEAVY:
        out[name] = f"yes, {own[name] / 1000:.0f} ms" if loaded[name] else "no"
    return out


def main(argv: list[str] | None = None) -> int:
    try:
        return run(argv)
    except HarnessError as exc:
        print(f"cli_startup: {exc}", file=sys.stderr)
        return 2


def run(argv: list[str] | None = None) -> int:
    ap = tree_arguments(__doc__)
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (default 7)")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    tmp = work_directory(args.keep, "graphcal-startup-")
    try:
        trees = baseline_and_current(args, tmp)
        scratch = {}
        for t in trees:
            scratch[t.label] = tmp / "run" / t.label
            scratch[t.label].mkdir(parents=True)
            t.check_import(scratch[t.label])
        gen = tmp / "run" / "gen"
        gen.mkdir()
        r = trees[0].run(SIMULATE, gen)
        if r.returncode != 0:
            raise HarnessError(f"simulating the dataset failed:\n{r.stderr.decode()}")
        print(r.stdout.decode().strip())
        for t in trees:
            shutil.copytree(gen / DATASET, scratch[t.label] / DATASET)

        measures = {
            "--help: python -m graphcal": lambda t: [*t.launcher, "--help"],
            "--help: graphcal.cli:main": lambda t: [sys.executable, "-c", ENTRY.format(root=str(t.root))],
            "solve 12k: python -m graphcal": lambda t: [*t.launcher, "solve", DATASET, "--json", "out.json"],
        }
        wall = {(m, t.label): [] for m in measures for t in trees}
        cpu = {(m, t.label): [] for m in measures for t in trees}
        for t in trees:  # warm-up (file cache, matplotlib font cache), not timed
            for make in measures.values():
                timed(make(t), scratch[t.label], t.env)
        for i in range(args.rounds):
            for t in trees if i % 2 == 0 else trees[::-1]:
                for m, make in measures.items():
                    w, c = timed(make(t), scratch[t.label], t.env)
                    wall[m, t.label].append(w)
                    cpu[m, t.label].append(c)
            print(f"round {i + 1}/{args.rounds}: " + ", ".join(
                f"{t.label} help {wall['--help: python -m graphcal', t.label][-1]:.2f} s solve "
                f"{wall['solve 12k: python -m graphcal', t.label][-1]:.2f} s" for t in trees), flush=True)
        same = (scratch["baseline"] / "out.json").read_bytes() == (scratch["current"] / "out.json").read_bytes()
        mods = {t.label: heavy_modules(t, scratch[t.label]) for t in trees}

        load = os.getloadavg()[0]
        print(f"\n{args.rounds} rounds, interleaved; {os.cpu_count()} cores; load average {load:.2f} at the end")
        print(f"{'seconds (whole process)':34s} {'baseline':>8s} {'':7s}   {'current':>8s} {'':7s}   "
              f"{'current - baseline':>17s}  {'current / baseline':>13s}")
        print(f"{'':34s} {'median':>8s} {'min':>7s}   {'median':>8s} {'min':>7s}   {'median':>8s} {'min':>8s}  "
              f"{'median':>6s} {'min':>6s}")
        for m in measures:
            for kind, table in (("wall", wall), ("cpu", cpu)):
                a, b = table[m, "baseline"], table[m, "current"]
                ma, mb = statistics.median(a), statistics.median(b)
                print(f"{m + ' ' + kind:34s} {ma:8.3f} {min(a):7.3f}   {mb:8.3f} {min(b):7.3f}   "
                      f"{mb - ma:+8.3f} {min(b) - min(a):+8.3f}  {mb / ma:6.3f} {min(b) / min(a):6.3f}")
        print(f"solve 12k output (out.json) byte-identical between the trees: {'yes' if same else 'NO'}")
        print("\n--help: heavy packages in sys.modules after building the parser (baseline: "
              f"{mods['baseline']['_how']}, current: {mods['current']['_how']}); import time of the "
              "package's own modules (self times summed) in python -X importtime -m graphcal --help")
        print(f"{'package':12s} {'baseline':>16s} {'current':>16s}")
        for name in ("_modules", *HEAVY):
            print(f"{'modules' if name == '_modules' else name:12s} {mods['baseline'][name]:>16s} "
                  f"{mods['current'][name]:>16s}")
        print(f"\ntotal {time.perf_counter() - t0:.1f} s" + (f"; kept in {tmp}" if args.keep else ""))
        return 0
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
