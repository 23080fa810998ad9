"""Program planning speed: ``graphcal program`` and ``graphcal setup`` against a baseline commit, in the same run.

The baseline is the ``graphcal`` and ``factors`` packages of ``--baseline``
(a git revision; default the commit before the batched IK), extracted with
``git archive`` into a temporary directory; the current code is this
checkout. Every case runs as child processes, ``python -c`` calling
``graphcal.cli.main`` with the package directory first on ``sys.path``,
the baseline's and the current code's interleaved round by round (so load
from elsewhere hits both alike), ``OPENBLAS_NUM_THREADS=1``. CPU time
(user + system) comes from ``os.wait4``. Each child writes the program CSV;
the two programs are compared: targets, kinds and the largest joint
difference (rad), and the report's lines (the prediction of ``setup``).

Cases (``--cases``, comma-separated):

- ``program``: ``graphcal program --robot irb140 --fixture 0.45,0.10,0.15
  --rod-length 0.25`` (the issue's command, defaults otherwise);
- ``table``: the other rows of the README's table of default programs, one case each (``program6640``:
  the IRB 6640 at its default set-up, ``program6640box``: at (1.62, -1.13, 0.32) m, rod 0.8 m,
  ``programpanda``: the built-in Panda, ``programurdf``: ``panda.urdf --tip ball_link``,
  ``programurdf8``: ``panda.urdf --tip panda_link8 --tool 0,0,0.2405``), each run in the
  baseline's and the current code, as ``program``;
- ``slow``: the redundant and URDF arms at their default set-ups, one case each (``programiiwa``: ``--robot
  iiwa14``, ``programgen3``: ``gen3lite.urdf --tip ball_link``);
- ``refine``: the same with the 16 spirals of ``DENSE_DIRECTIONS`` (the
  set-up search's refine step: the pool split into passes);
- ``setup140``: ``graphcal setup`` over the README's IRB 140 box (``--box
  0.25,-0.35,0.1,0.5,0.35,0.3 --rod-length 0.25 --poses 400``);
- ``setup6640``: the README's IRB 6640 box (``0.81,-1.13,0.32,1.62,1.13,0.97``,
  rod 0.8 m, 400 poses, ``--steps 2``): about 20 minutes for the baseline.

The current code's ``setup`` runs with ``--jobs`` (default 2: the wall time
on two cores; the CPU time is the parent's and its workers'), which the
baseline does not have.

Run: ``python benchmarks/program_speed.py [--cases program,refine] [--repeat 3] [--baseline REV]``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: the commit the batched IK and the reuse of solved prefixes started from
BASELINE = "c3f7e17"
#: the ``slow`` cases: the redundant and URDF arms, not in the README's table
SLOW = ["programiiwa", "programgen3"]


def _cases() -> dict[str, list[str]]:
    from graphcal.program.options import DENSE_DIRECTIONS

    program = ["program", "--robot", "irb140", "--fixture", "0.45,0.10,0.15", "--rod-length", "0.25"]
    dense = ["--spiral=" + ",".join(f"{float(v):.6f}" for v in d) for d in DENSE_DIRECTIONS]
    urdf = str(ROOT / "tests" / "data" / "mukca" / "urdf" / "panda.urdf")
    return {
        "program": program,
        "program6640": ["program", "--robot", "irb6640"],
        "program6640box": ["program", "--robot", "irb6640", "--fixture", "1.62,-1.13,0.32", "--rod-length", "0.8"],
        "programpanda": ["program", "--robot", "panda"],
        "programurdf": ["program", "--robot", urdf, "--tip", "ball_link"],
        "programurdf8": ["program", "--robot", urdf, "--tip", "panda_link8", "--tool", "0,0,0.2405"],
        "programiiwa": ["program", "--robot", "iiwa14"],
        "programgen3": ["program", "--robot", str(Path(urdf).with_name("gen3lite.urdf")), "--tip", "ball_link"],
        "refine": program + dense,
        "setup140": ["setup", "--robot", "irb140", "--box", "0.25,-0.35,0.1,0.5,0.35,0.3", "--rod-length", "0.25",
                     "--poses", "400"],
        "setup6640": ["setup", "--robot", "irb6640", "--box", "0.81,-1.13,0.32,1.62,1.13,0.97", "--rod-length",
                      "0.8", "--poses", "400", "--steps", "2"],
    }


def _extract(revision: str, into: Path) -> Path:
    """The ``graphcal`` and ``factors`` packages of ``revision`` in ``into`` (via ``git archive``)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, "graphcal", "factors"],
                             check=True, capture_output=True).stdout
    into.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def _run(code: Path, argv: list[str], csv: Path, cwd: Path) -> tuple[float, float, str]:
    """CPU s (user + system, ``os.wait4``), wall s and stdout of ``graphcal ARGV --csv CSV`` from ``code``."""
    script = (f"import sys; sys.path.insert(0, {str(code)!r}); from graphcal.cli import main; "
              f"sys.exit(main({argv + ['--csv', str(csv)]!r}))")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "PYTHONPATH")}
    env["OPENBLAS_NUM_THREADS"] = "1"
    with tempfile.TemporaryFile(mode="w+") as out, tempfile.TemporaryFile(mode="w+") as err:
        start = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-c", script], stdout=out, stderr=err, env=env, cwd=cwd)
        _, status, usage = os.wait4(proc.pid, 0)  # its workers' CPU too: they are waited for by the child
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            raise SystemExit(f"{' '.join(argv)} from {code} failed ({proc.returncode}): {err.read().strip()[-400:]}")
        out.seek(0)
        return usage.ru_utime + usage.ru_stime, wall, out.read()


def _compare(old: Path, new: Path) -> str:
    """Targets, kinds and the largest joint difference (rad) between two program CSVs."""
    import pandas as pd

    a, b = pd.read_csv(old, comment="#"), pd.read_csv(new, comment="#")
    if old.read_bytes() == new.read_bytes():
        return f"{len(a)} targets, byte-identical"
    if len(a) != len(b) or list(a["kind"]) != list(b["kind"]):
        return (f"DIFFERENT: {len(a)} -> {len(b)} targets, {int((a['kind'] == 'spiral').sum())} -> "
                f"{int((b['kind'] == 'spiral').sum())} recorded")
    joints = [c for c in a.columns if c.startswith("q")]
    return f"{len(a)} targets, same kinds, joints within {np.abs(a[joints].values - b[joints].values).max():.1e} rad"


def _report_difference(old: str, new: str) -> str:
    """The report lines that differ (except the ``wrote`` lines), or "same report"."""
    keep = [[line for line in text.splitlines() if not line.startswith("wrote ")] for text in (old, new)]
    changed = [(a, b) for a, b in zip(*keep, strict=False) if a != b]
    if not changed and len(keep[0]) == len(keep[1]):
        return "same report"
    lines = f" ({len(keep[0])} -> {len(keep[1])} lines)" if len(keep[0]) != len(keep[1]) else ""
    return f"report differs{lines}: " + "; ".join(f"{a.strip()!r} -> {b.strip()!r}" for a, b in changed[:4])


def _quality(text: str) -> str:
    """The prediction of a ``program`` report in a few words: condition number, worst and median std / bound,
    the recorded poses and targets, and whether the collision check is clean."""
    cond = re.search(r"scaled condition number ([0-9.]+)", text)
    bound = re.search(r"std / reachable-pose bound .*?: worst ([0-9.]+) \((\S+)\), median ([0-9.]+)", text)
    recorded = re.search(r"(\d+) of (\d+) planned targets exported: (\d+) spiral", text)
    clean = "clean" if "collisions: none" in text else "COLLIDES"
    if not (cond and bound and recorded):
        return "no prediction"
    return (f"condition {cond.group(1)}, std / bound worst {bound.group(1)} ({bound.group(2)}), median "
            f"{bound.group(3)}, {recorded.group(3)} recorded of {recorded.group(1)} targets, {clean}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--cases", default="program,refine",
                        help="comma-separated, of: table, slow, " + ", ".join(_cases()))
    parser.add_argument("--repeat", type=int, default=3, help="rounds per case (setup cases: 1)")
    parser.add_argument("--current", help="git revision to measure instead of this checkout's working tree")
    parser.add_argument("--jobs", type=int, default=2, help="the current code's setup --jobs (default 2)")
    parser.add_argument("--baseline", default=BASELINE, help=f"git revision to compare with (default {BASELINE})")
    args = parser.parse_args()
    cases = _cases()
    groups = {"table": [k for k in cases if k.startswith("program") and k not in ("program", *SLOW)], "slow": SLOW}
    names = [n for name in args.cases.split(",") for n in groups.get(name, [name])]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        base = _extract(args.baseline, (work / "baseline"))
        current = ROOT if args.current is None else _extract(args.current, work / "current")
        print(f"baseline {args.baseline} (git archive), current {args.current or ROOT}; CPU = user + system s of the "
              f"child; load average {os.getloadavg()[0]:.1f}")
        print(f"{'case':>14} {'code':>9} {'cpu s':>8} {'wall s':>8}  (best of the rounds)")
        for name in names:
            argv = cases[name]
            rounds = 1 if name.startswith("setup") else args.repeat
            best: dict[str, tuple[float, float, str]] = {}
            for _ in range(rounds):
                for label, code in (("baseline", base), ("current", current)):
                    jobs = ["--jobs", str(args.jobs)] if label == "current" and name.startswith("setup") else []
                    cpu, wall, text = _run(code, argv + jobs, work / f"{name}-{label}.csv", work)
                    if label not in best or cpu < best[label][0]:
                        best[label] = (cpu, wall, text)
            for label in ("baseline", "current"):
                print(f"{name:>14} {label:>9} {best[label][0]:8.2f} {best[label][1]:8.2f}  {_quality(best[label][2])}")
            ratio = best["baseline"][0] / best["current"][0]
            print(f"{name:>14} {'ratio':>9} {ratio:8.2f}x CPU, {best['baseline'][1] / best['current'][1]:.2f}x wall; "
                  f"{_compare(work / f'{name}-baseline.csv', work / f'{name}-current.csv')}; "
                  f"{_report_difference(best['baseline'][2], best['current'][2])}")


if __name__ == "__main__":
    main()
