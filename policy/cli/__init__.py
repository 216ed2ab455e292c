"""The `st2orl` command line (`main`), one module per command family.

Each command imports what it runs inside its `cmd_*` function, so that building the parser
(every command, `--help`, a typo) stays cheap, without torch, h5py or PyBullet; those imports are
lazy for that reason only (`tests/test_contracts.py` finds no circle, function-level imports included).
"""
