"""stability_monitor: postural stability of bipeds and humanoids, live and from bags."""

__version__ = '0.1.0'
