"""``dcomm-eval`` and ``dcomm-deploy``: evaluate a trained run in one process, or one process per agent
(grid) or graph partition (Cora).

Grid runs: both write ``{"episodes": [{"return", "length"}, ...], "wire_bits", "processes", ...}`` to
``--out``; the same ``--seed`` gives the same episodes, actions and wire bits in both. Cora runs:
``val_acc``, ``test_acc``, ``predictions_sha256``, ``cut_links`` and the wire bits on them; the
predictions are the same for every number of partitions.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

from dcomm.checkpoint import CheckpointError
from dcomm.link.faults import FaultConfig
from dcomm.io import write_json


def _parser(prog: str, what: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=what)
    p.add_argument("run_dir", type=Path, help="a finished run's directory (run_info.json, model.pt)")
    p.add_argument("--episodes", type=int, default=100, help="episodes, run side by side (default 100)")
    p.add_argument("--seed", type=int, default=0, help="env seed and the agents' shared seed (default 0)")
    p.add_argument("--out", type=Path, required=True, help="the JSON file to write")
    p.add_argument("--greedy", action="store_true", help="most likely actions instead of sampled ones")
    faults = p.add_argument_group("channel faults on every link (default: none)")
    faults.add_argument("--flip", type=float, default=0.0, help="bit flip rate, both directions")
    faults.add_argument("--flip-01", type=float, default=0.0, help="0 -> 1 flip rate (asymmetric)")
    faults.add_argument("--flip-10", type=float, default=0.0, help="1 -> 0 flip rate (asymmetric)")
    faults.add_argument("--erase", type=float, default=0.0, help="rate of lost frames")
    faults.add_argument("--delay", type=int, default=0, help="slots every frame arrives late")
    faults.add_argument("--hold", action="store_true",
                        help="RL runs: a receiver reads an erased message as the sender's last intact one (default: zeros)")
    p.add_argument("--partitions", type=int, default=None,
                   help="Cora runs: graph partitions, one per process (default: 1 for eval, 2 for deploy)")
    p.add_argument("--partitioner", choices=("metis", "blocks"), default="metis",
                   help="Cora runs: METIS parts (few cut links, default) or contiguous blocks of node ids")
    return p


def _run(args: argparse.Namespace, apart: bool) -> dict:
    from dcomm.deploy.world import DeployError, load_run, refuse_hold

    if args.episodes < 1:
        raise DeployError(f"--episodes must be >= 1, got {args.episodes}")
    if args.seed < 0:
        raise DeployError(f"--seed must be >= 0, got {args.seed}")
    faults = FaultConfig(flip=args.flip, flip_01=args.flip_01, flip_10=args.flip_10, erase=args.erase,
                         delay=args.delay, hold=args.hold)
    run = load_run(args.run_dir)
    refuse_hold(run.task, faults.hold)
    if run.task == "cora":
        from dcomm.deploy.graph import deploy_graph, evaluate_faults, evaluate_graph

        if faults.active:
            if apart or args.partitions not in (None, 1) or faults.delay:
                raise DeployError("faults on a Cora run apply to every link in one process: dcomm-eval without "
                                  "--partitions and --delay")
            return evaluate_faults(run, faults=faults, seed=args.seed)
        parts = args.partitions if args.partitions is not None else (2 if apart else 1)
        if not 1 <= parts <= run.data.num_nodes:
            raise DeployError(f"--partitions must be in 1..{run.data.num_nodes}, got {parts}")
        return (deploy_graph if apart else evaluate_graph)(run, partitions=parts, partitioner=args.partitioner)
    if args.partitions is not None:
        raise DeployError("--partitions applies to Cora runs; a grid run has one process per agent")
    if apart and getattr(run.objs.get("env"), "comm", 0):
        raise DeployError("this VMAS run talks through the env's own communication (env.comm), which stays inside "
                          "the env's process: dcomm-eval measures it, dcomm-deploy has no messages to send")
    from dcomm.deploy.eval import evaluate
    from dcomm.deploy.grid import deploy

    return (deploy if apart else evaluate)(run, episodes=args.episodes, seed=args.seed, faults=faults,
                                           greedy=args.greedy)


def _main(prog: str, what: str, apart: bool, argv: Optional[Sequence[str]]) -> int:
    args = _parser(prog, what).parse_args(argv)
    from dcomm.deploy.world import DeployError

    try:
        out = _run(args, apart)
    except (DeployError, CheckpointError, ValueError) as exc:
        print(f"{prog}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    write_json(args.out, out)
    if out["task"] == "cora":
        print(f"{prog}: {out['partitions']} partition(s), test accuracy {out['test_acc']:.4f}, {out['cut_links']} cut "
              f"links, {out['wire_bits']} wire bits on them, {len(out['processes'])} process(es) -> {args.out}")
    else:
        print(f"{prog}: {len(out['episodes'])} episodes, mean return {out['mean_return']:.3f}, "
              f"{out['wire_bits_per_message']:.1f} wire bits/message, {len(out['processes'])} process(es) -> {args.out}")
    return 0


def eval_main(argv: Optional[Sequence[str]] = None) -> int:
    return _main("dcomm-eval", "Evaluate a trained run with every agent (or graph partition) in this process.",
                 False, argv)


def deploy_main(argv: Optional[Sequence[str]] = None) -> int:
    return _main("dcomm-deploy", "Run a trained run's agents (or graph partitions) as separate processes over "
                 "ZeroMQ on 127.0.0.1.", True, argv)


__all__ = ["deploy_main", "eval_main"]
