"""Launchers: the pre-flight's check of their settings, and ``launcher=ray`` kept on this machine.

:func:`check_launcher` refuses, before anything runs, a launcher setting that would fail only once
the sweep starts (``hydra.launcher.n_jobs=0`` ends in joblib's traceback).

``launcher=ray``: keep hydra-ray-launcher's Ray on this machine and stop it when the sweep ends.

A local Ray binds its servers to the machine's network address, even when given 127.0.0.1, unless
Ray's cluster mode is off, and it reports usage stats. :class:`RayLocal`, a Hydra callback that
``conf/launcher/ray.yaml`` installs, turns both off before the launcher starts Ray, drops the
local-only ``ray.init`` settings when the address of an existing cluster is given, and shuts Ray
down after the last job (Optuna launches in batches, so Ray stays up between them), so no raylet
or GCS server outlives the ``dcomm`` command. Hydra accepts launchers only from the
``hydra_plugins`` package, hence a callback rather than a launcher subclass.
"""

from __future__ import annotations

import logging
import os
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, open_dict, read_write

log = logging.getLogger(__name__)
JOBLIB = "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"

# ray.init settings that only make sense when dcomm starts Ray itself (see conf/launcher/ray.yaml).
LOCAL_ONLY = ("num_cpus", "object_store_memory", "include_dashboard", "_node_ip_address", "_temp_dir")
# Read when Ray starts, and inherited by every process it starts.
TELEMETRY_OFF = {"RAY_USAGE_STATS_ENABLED": "0"}
# Ray's switch for clusters (off on Windows/macOS): off, it keeps a node address of 127.0.0.1
# instead of replacing it by the machine's network address. Ray's processes read it at import;
# the driver has imported Ray already (torchrl imports it), so its constant is switched too.
LOCALHOST_ONLY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


class LauncherError(ValueError):
    """A launcher setting that cannot run; the message is one line naming the key."""


def check_launcher(cfg: DictConfig) -> None:
    """Check the launcher settings of a composed config (with its ``hydra`` node) that a sweep uses.

    joblib: ``n_jobs`` is a whole number, not 0 (joblib: "n_jobs == 0 has no meaning"); a negative
    one is joblib's count from the machine's cores (-1: one job per core), as conf/launcher/joblib.yaml says.
    """
    launcher = cfg.hydra.get("launcher") or {}
    if str(launcher.get("_target_")) == JOBLIB:
        n_jobs = launcher.get("n_jobs")
        if n_jobs is not None and (isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0):
            raise LauncherError(f"hydra.launcher.n_jobs must be a non-zero integer (jobs at once; -1: one per CPU "
                                f"core), got {n_jobs!r}")


class RayLocal(Callback):
    """Telemetry off, a localhost-only local Ray (or the given cluster), ``ray.shutdown()`` at the end."""

    def __init__(self) -> None:
        self._cluster_mode: bool | None = None  # Ray's switch before on_multirun_start changed it

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        for key, value in TELEMETRY_OFF.items():  # unless the environment says otherwise
            os.environ.setdefault(key, value)
        init = config.hydra.launcher.ray.init
        if init.get("address"):
            with read_write(init), open_dict(init):
                for key in LOCAL_ONLY:  # None: Ray's default (the plugin fills in only missing keys)
                    init[key] = None
            return
        os.environ.update(LOCALHOST_ONLY)
        import ray._private.ray_constants as ray_constants

        self._cluster_mode = ray_constants.ENABLE_RAY_CLUSTER
        ray_constants.ENABLE_RAY_CLUSTER = False

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        import ray

        if ray.is_initialized():
            log.info("shutting Ray down")
            ray.shutdown()
        if self._cluster_mode is not None:
            import ray._private.ray_constants as ray_constants

            ray_constants.ENABLE_RAY_CLUSTER, self._cluster_mode = self._cluster_mode, None
