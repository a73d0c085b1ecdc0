# @package _global_
# Sweep jobs as Ray tasks (hydra-ray-launcher). By default dcomm starts a private Ray on this machine:
# every Ray process binds 127.0.0.1 only, the dashboard is off, usage stats (telemetry) are off, and
# Ray is shut down when the sweep ends. To run on an existing cluster instead, give its address:
#   dcomm -m launcher=ray hydra.launcher.ray.init.address=auto ...     (or ray://<head>:10001)
# The settings marked "local Ray" are then dropped (the cluster has its own); telemetry stays off.
defaults:
  - override /hydra/launcher: ray
hydra:
  launcher:
    ray:
      init:
        address: null                   # null: start a local Ray; "auto" or ray://host:port: join that cluster
        num_cpus: null                  # local Ray: CPUs it may use (null: all cores)
        object_store_memory: 100000000  # local Ray: bytes of /dev/shm for objects (jobs pass only configs and metrics)
        include_dashboard: false        # local Ray: no dashboard web server
        _node_ip_address: 127.0.0.1     # local Ray: the address every Ray process binds
        _temp_dir: null                 # local Ray: session folder with logs and sockets (null: /tmp/ray)
      remote:
        num_cpus: 1                     # CPUs reserved per job: jobs at once = Ray's CPUs / this
  callbacks:
    ray_local:
      _target_: dcomm.launchers.RayLocal   # sets the environment for the above; ray.shutdown() at the end
