"""What a lossy link does to one message: per-message frames (:mod:`~dcomm.link.frames`) and the
faults on them (:mod:`~dcomm.link.faults`: flips, erasures, delay)."""
