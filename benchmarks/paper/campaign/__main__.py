"""python -m benchmarks.paper.campaign status|run|record|report (docs/campaign/README.md).

Exit status: 0 done; 1 a run failed, a record differs from its rerun, or (report --check) an output is
stale; 2 bad input (one line on stderr, nothing written); 128 + n after signal n (the runs checkpoint,
``run`` again resumes them).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys

from . import PAPER


def _parts(a) -> str:
    """The --part options of a run invocation, to repeat in its "continue with" line."""
    return "".join(f" --part {p}" for p in (getattr(a, "part", None) or ()))


def main(argv=None, campaign=PAPER) -> int:
    from mpfield.errors import ConfigError, Interrupted

    from . import report, runs
    ap = argparse.ArgumentParser(prog="python -m benchmarks.paper.campaign", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    tiers = dict(choices=("core", "second", "all"), default="all",
                 help="which tier (default all; run does the core tier's parts first in any case)")
    p = sub.add_parser("status", help="list what is missing, running and done")
    p.add_argument("--tier", **tiers)
    p = sub.add_parser("run", help="plan and start or resume the missing runs through mpfield sweep")
    p.add_argument("--tier", **tiers)
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2)")
    p.add_argument("--threads", type=int, default=1, help="numba threads per run (default 1)")
    p.add_argument("--part", action="append", metavar="NAME",
                   help="only this part of the tier (repeatable; the parts: python -m benchmarks.paper.campaign status)")
    p.add_argument("--no-record", action="store_true", help="do not record each run as it completes")
    p.add_argument("--dry-run", action="store_true", help="print the mpfield sweep selections, run nothing")
    p = sub.add_parser("record", help="write the records of the complete runs")
    p.add_argument("--force", action="store_true", help="replace a record whose rerun differs")
    p = sub.add_parser("report", help="tables, figures, verdicts from the committed records")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if an output is stale")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    chosen = campaign.tiers if getattr(a, "tier", "all") == "all" else (a.tier,)
    try:
        if a.cmd == "status":
            states = runs.status(campaign, chosen)
            print(runs.format_status(states))
            print(runs.remaining_text(states, runs.recorded_rates(campaign)))
        elif a.cmd == "run":
            reps = runs.run(campaign, chosen, jobs=a.jobs, threads=a.threads, record_done=not a.no_record,
                            dry_run=a.dry_run, parts=a.part)
            for r in reps:
                print(f"{runs.relpath(r.directory)}: {r.summary()}")
            lost = sum(len(r.not_done) for r in reps)
            if lost:
                print(f"{lost} runs not done: worker processes died (killed, or out of memory?) through every "
                      f"restart of the pool; continue with: python -m benchmarks.paper.campaign run --tier {a.tier}{_parts(a)}",
                      file=sys.stderr)
            if any(r.failed for r in reps) or lost:
                return 1
        elif a.cmd == "record":
            done = runs.record(campaign, force=a.force)
            for rid, what in done:
                print(f"{rid}: {what}")
            if not done:
                print("no complete run without a record")
            if any(w.startswith("differs") and "kept" in w for _, w in done):
                return 1
        elif a.cmd == "report":
            if a.check:
                bad = report.stale(campaign)
                if bad:
                    print(f"stale: {', '.join(bad)}; run python -m benchmarks.paper.campaign report", file=sys.stderr)
                    return 1
                return 0
            for p in report.write(campaign):
                print(runs.relpath(p))
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except Interrupted as e:
        if a.cmd == "run":
            print(f"campaign interrupted by {signal.Signals(e.signum).name}: its runs stopped at a checkpoint or before "
                  f"writing anything; continue with: python -m benchmarks.paper.campaign run --tier {a.tier}{_parts(a)}",
                  file=sys.stderr)
        else:
            print(str(e), file=sys.stderr)
        return e.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
