"""``hydra/sweeper=dcomm``: Hydra's basic sweeper plus ``arms``, a list of override lines.

    hydra:
      sweeper:
        arms:                               # each line: a product of its own sweeps
          - channel=real
          - channel=discrete channel.levels=16,8,4,2
        params:                             # crossed with every arm
          seed: range(5)

gives 5 x 5 jobs: every arm line's jobs in turn, each crossed with the params, then the command
line's overrides as in the basic sweeper (``dcomm.sweeps.job_list`` has the exact rule). Without
``arms`` it is the basic sweeper. It only makes the job override lists; launching (local, joblib,
ray, slurm) stays the launcher's, in batches of ``max_batch_size`` jobs (null: all at once).

Hydra finds this module because it lives in the ``hydra_plugins`` namespace package; it imports
only Hydra at scan time (``dcomm`` is imported when a sweep starts). No ``from __future__ import
annotations`` here: Hydra's scanner runs the module before it is in ``sys.modules``, and a dataclass
with string annotations cannot be built then.
"""

import logging
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.config_store import ConfigStore

log = logging.getLogger(__name__)


@dataclass
class DcommSweeperConf:
    _target_: str = "hydra_plugins.dcomm_sweeper.dcomm_sweeper.DcommSweeper"
    max_batch_size: Optional[int] = None    # jobs handed to the launcher at once (null: all)
    params: Optional[Dict[str, str]] = None  # key -> sweep, crossed with everything (as the basic sweeper)
    arms: Optional[List[str]] = None         # override lines, each a product of its own sweeps


ConfigStore.instance().store(group="hydra/sweeper", name="dcomm", node=DcommSweeperConf, provider="dcomm")


class DcommSweeper(BasicSweeper):
    """The basic sweeper whose job list is ``dcomm.sweeps.job_list(params, arms, arguments)``."""

    def __init__(self, max_batch_size: Optional[int] = None, params: Optional[Dict[str, str]] = None,
                 arms: Optional[List[str]] = None) -> None:
        super().__init__(max_batch_size=max_batch_size, params=params)
        self.arms = [str(line) for line in arms or []]

    def sweep(self, arguments: List[str]) -> Any:
        if not self.arms:
            return super().sweep(arguments)
        from dcomm.sweeps import job_list

        jobs = job_list(self.params, self.arms, arguments)
        log.info("dcomm sweeper: %d arm line(s) -> %d jobs", len(self.arms), len(jobs))
        self._jobs = jobs
        return super().sweep(arguments)

    def split_arguments(self, overrides: Sequence[Any], max_batch_size: Optional[int]) -> List[List[List[str]]]:
        """Called by ``BasicSweeper.sweep`` on the parsed params + arguments: with arms, the batches
        of ``job_list`` instead (the same order and job numbers as ``job_list``)."""
        jobs = getattr(self, "_jobs", None)
        if jobs is None:
            return BasicSweeper.split_arguments(overrides, max_batch_size)
        assert max_batch_size is None or max_batch_size > 0
        return list(BasicSweeper.split_overrides_to_chunks(jobs, max_batch_size)) if jobs else [[]]
