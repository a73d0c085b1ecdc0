"""``dcomm-eval`` and ``dcomm-deploy``: evaluate a trained run in one process, or with every end
(agent, graph partition) in its own process.

Which ends a run has, and which options apply to it, is its task's business
(:class:`dcomm.deploy.base.Trained`); an option that does not apply is refused in one line. Arguments
are checked before anything heavy is imported.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

from dcomm.io import write_json


def _at_least(low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value
    return parse


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a rate, got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must lie in [0, 1], got {value}")
    return value


def _parser(prog: str, what: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=what)
    p.add_argument("run_dir", type=Path, help="a finished run's directory (run_info.json, model.pt)")
    p.add_argument("--episodes", type=_at_least(1), default=100, help="episodes, run side by side (default 100)")
    p.add_argument("--seed", type=_at_least(0), default=0, help="env seed and the agents' shared seed (default 0)")
    p.add_argument("--out", type=Path, required=True, help="the JSON file to write")
    p.add_argument("--greedy", action="store_true", help="most likely actions instead of sampled ones")
    faults = p.add_argument_group("channel faults on every link (default: none)")
    faults.add_argument("--flip", type=_rate, default=0.0, help="bit flip rate, both directions")
    faults.add_argument("--flip-01", type=_rate, default=0.0, help="0 -> 1 flip rate (asymmetric)")
    faults.add_argument("--flip-10", type=_rate, default=0.0, help="1 -> 0 flip rate (asymmetric)")
    faults.add_argument("--erase", type=_rate, default=0.0, help="rate of lost frames")
    faults.add_argument("--delay", type=_at_least(0), default=0, help="slots every frame arrives late")
    faults.add_argument("--hold", action="store_true",
                        help="team runs: a receiver reads an erased message as the sender's last intact one (default: zeros)")
    p.add_argument("--partitions", type=_at_least(1), default=None,
                   help="graph runs: partitions, one per process (default: 1 for eval, 2 for deploy)")
    p.add_argument("--partitioner", choices=("metis", "blocks"), default="metis",
                   help="graph runs: METIS parts (few cut links, default) or contiguous blocks of node ids")
    return p


def _options(args: argparse.Namespace, parser: argparse.ArgumentParser):
    from dcomm.deploy.base import OPTIONS, Options
    from dcomm.link.faults import FaultConfig

    given = frozenset(o for o in OPTIONS if getattr(args, o[2:].replace("-", "_")) != parser.get_default(
        o[2:].replace("-", "_")))
    faults = FaultConfig(flip=args.flip, flip_01=args.flip_01, flip_10=args.flip_10, erase=args.erase,
                         delay=args.delay, hold=args.hold)
    return Options(episodes=args.episodes, seed=args.seed, greedy=args.greedy, faults=faults,
                   partitions=args.partitions, partitioner=args.partitioner, given=given)


def _run(args: argparse.Namespace, parser: argparse.ArgumentParser, apart: bool) -> tuple[dict, str]:
    from dcomm.deploy.base import load_run

    opts = _options(args, parser)
    run = load_run(args.run_dir)
    run.check(opts.given)
    out = run.deploy(opts) if apart else run.evaluate(opts)
    return out, run.summary(out)


def _main(prog: str, what: str, apart: bool, argv: Optional[Sequence[str]]) -> int:
    parser = _parser(prog, what)
    args = parser.parse_args(argv)
    from dcomm.checkpoint import CheckpointError
    from dcomm.deploy.base import DeployError
    from dcomm.deploy.transport import TransportError

    try:
        out, line = _run(args, parser, apart)
    except (DeployError, CheckpointError, TransportError, ValueError) as exc:
        print(f"{prog}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; every process it started is stopped", file=sys.stderr)
        return 130
    write_json(args.out, out)
    print(f"{prog}: {line} -> {args.out}")
    return 0


def eval_main(argv: Optional[Sequence[str]] = None) -> int:
    return _main("dcomm-eval", "Evaluate a trained run with every agent (or graph partition) in this process.",
                 False, argv)


def deploy_main(argv: Optional[Sequence[str]] = None) -> int:
    return _main("dcomm-deploy", "Run a trained run's agents (or graph partitions) as separate processes over "
                 "ZeroMQ on 127.0.0.1.", True, argv)


__all__ = ["deploy_main", "eval_main"]
