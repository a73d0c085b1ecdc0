"""dcomm's Hydra sweeper plugin (``hydra/sweeper=dcomm``): the basic sweeper plus ``arms``."""
