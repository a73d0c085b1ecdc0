"""The ``dcomm-report`` command: ``dcomm-report <sweep or run dir> [--out DIR] [--title TEXT]``.

``dcomm-report outputs/sweeps/cora_levels --out docs/results/cora_levels`` writes a page that can be
committed: report.md (relative links to its CSVs and PNGs), stamped with the runs' commits, dates and
machines, and no absolute path of the machine that wrote it."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Optional

from dcomm.report.collect import ReportError, collect


class _Stderr(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at the time (so repeated in-process calls behave)."""

    @property
    def stream(self):  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:
        pass


def _log_to_stderr(level: int) -> None:
    """Progress of ``dcomm.report`` on stderr, one handler however often ``main`` runs."""
    logger = logging.getLogger("dcomm.report")
    logger.setLevel(level)
    logger.propagate = False
    if not any(isinstance(h, _Stderr) for h in logger.handlers):
        handler = _Stderr()
        handler.setFormatter(logging.Formatter("dcomm-report: %(message)s"))
        logger.addHandler(handler)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dcomm-report",
        description="Tables (mean and 95% t-CI over seeds, thesis numbers beside) and figures for a dcomm sweep "
                    "or run directory. Works on partly finished sweeps and says what is missing.")
    p.add_argument("path", type=Path, help="a sweep directory (or a folder of sweeps), or one run directory")
    p.add_argument("--out", type=Path, default=None, help="where to write the report (default: <path>/report), "
                   "e.g. docs/results/<name>")
    p.add_argument("--title", default=None, help="the page's heading (default: 'dcomm report: <directory name>')")
    p.add_argument("-q", "--quiet", action="store_true", help="only warnings on stderr")
    return p


def main(argv: Optional[list[str]] = None) -> None:
    """Entry point of the ``dcomm-report`` console script."""
    args = _parser().parse_args(argv)
    _log_to_stderr(logging.WARNING if args.quiet else logging.INFO)
    try:
        col = collect(args.path)
        from dcomm.report.document import build_report  # matplotlib only once there is something to draw

        out = args.out if args.out is not None else args.path / "report"
        try:
            report = build_report(col, out, title=args.title)
        except OSError as exc:
            raise ReportError(f"{out}: cannot write the report ({exc.strerror or exc})") from exc
    except ReportError as exc:
        sys.stderr.write(f"dcomm-report: error: {exc}\n")
        sys.exit(2)
    sys.stdout.write(f"report written to {report}\n")


if __name__ == "__main__":
    main()
