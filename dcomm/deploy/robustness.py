"""``dcomm-robustness``: a trained run's score against channel faults, for ``dcomm-report``.

For each run directory it asks the run (:meth:`dcomm.deploy.base.Trained.robustness`: the same
evaluation for every setting) for its score with no faults, at each bit flip rate, and at each
erasure rate, and writes ``<run>/robustness.json``::

    {"seed": S, "episodes": E, "task": T, "score": {"key", "label", "what"},
     "rows": [{"fault": "flip" | "erase", "rate": p, <score key>: ..., "erased_fraction": ...}, ...]}

What the score is comes from the run's task (a team's return, or its return over the shortest
paths' on the grid; a graph's test accuracy, where ``--episodes`` does not apply); the fault-free
point is in both series, at rate 0. With ``--hold`` (teams) every receiver reads an erased message
as the sender's last intact one, and the rows go to ``<run>/robustness_hold.json`` instead.
``dcomm-report`` draws the score against each rate, one line per arm and receiver.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

from dcomm.io import write_json

FILE = "robustness.json"
HOLD_FILE = "robustness_hold.json"
FLIPS = (0.01, 0.05, 0.1)
ERASES = (0.1, 0.3, 0.5)


def measure(run_dir: Path, *, episodes: int, seed: int, flips: Sequence[float] = FLIPS,
            erases: Sequence[float] = ERASES, hold: bool = False, log=None) -> dict[str, Any]:
    """The rows of ``robustness.json`` (with ``hold``: ``robustness_hold.json``) for one run; the run
    scores itself (:meth:`dcomm.deploy.base.Trained.robustness`), and ``score`` names the key."""
    from dcomm.deploy.base import load_run
    from dcomm.link.faults import FaultConfig

    run = load_run(run_dir)
    run.check(frozenset({"--hold"} if hold else ()))
    settings = [("none", 0.0, FaultConfig(hold=hold))]
    settings += [("flip", p, FaultConfig(flip=p, hold=hold)) for p in flips]
    settings += [("erase", p, FaultConfig(erase=p, hold=hold)) for p in erases]
    rows = []
    for kind, rate, faults in settings:
        row = {"rate": rate, **run.robustness(faults, episodes=episodes, seed=seed)}
        erased, received = row.pop("erased"), row.pop("received")
        row["erased_fraction"] = erased / max(received, 1)
        rows += [{"fault": k, **row} for k in (("flip", "erase") if kind == "none" else (kind,))]
        if log is not None:
            log(f"{run_dir}: {faults.label()}: {run.score.label} {row[run.score.key]:.4f}, "
                f"{row['erased_fraction']:.0%} of messages erased")
    return {"seed": seed, "episodes": episodes, "task": run.task, "hold": hold, "rows": rows,
            "score": {"key": run.score.key, "label": run.score.label, "what": run.score.what}}


def _rates(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated rates, got {text!r}") from None
    bad = [v for v in values if not 0 < v <= 1]
    if bad:
        raise argparse.ArgumentTypeError(f"rates must lie in (0, 1], got {bad[0]}")
    return values


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="dcomm-robustness", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dirs", type=Path, nargs="+", help="finished run directories")
    p.add_argument("--episodes", type=int, default=256, help="episodes per setting (default 256)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    p.add_argument("--flips", type=_rates, default=list(FLIPS), help="bit flip rates (default 0.01,0.05,0.1)")
    p.add_argument("--erases", type=_rates, default=list(ERASES), help="erasure rates (default 0.1,0.3,0.5)")
    p.add_argument("--hold", action="store_true", help="RL runs: receivers read an erased message as the "
                   f"sender's last intact one (writes {HOLD_FILE})")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.seed < 0:
        print("dcomm-robustness: error: --episodes must be >= 1 and --seed >= 0", file=sys.stderr)
        return 2
    from dcomm.checkpoint import CheckpointError
    from dcomm.deploy.base import DeployError
    from dcomm.deploy.transport import TransportError

    for run_dir in args.run_dirs:
        try:
            data = measure(run_dir, episodes=args.episodes, seed=args.seed, flips=args.flips, erases=args.erases,
                           hold=args.hold, log=lambda line: print(line, flush=True))
        except (DeployError, CheckpointError, TransportError, ValueError) as exc:
            print(f"dcomm-robustness: error: {str(exc).splitlines()[0]}", file=sys.stderr)
            return 2
        path = run_dir / (HOLD_FILE if args.hold else FILE)
        write_json(path, data)
        print(f"dcomm-robustness: wrote {path}")
    return 0


__all__ = ["ERASES", "FILE", "FLIPS", "HOLD_FILE", "main", "measure"]


if __name__ == "__main__":
    sys.exit(main())
