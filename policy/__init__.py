"""st2orl: offline-RL crowd navigation (ST2-ORL) and its baselines."""
__version__ = "0.1.0"
