"""Offline learners, one file each: `bc` (behaviour cloning) and `iql` (ST2-ORL and the IQL baseline)."""
