"""The `st2orl` command line (`main`), one module per command family.

Each command imports what it runs inside its `cmd_*` function, so that building the parser
(every command, `--help`, a typo) stays cheap, without torch, h5py or PyBullet; those imports are
lazy for that reason only (`tests/test_contracts.py` finds no circle, function-level imports included).
The parsers whose flags are generated from configs that live beside torch or PyBullet (`train`'s
families, `deploy`, `sim2sim`) are built only when their command runs, and then load what those
configs' modules load (`st2orl train --help`: torch, about 2 s).
"""

import os

# One BLAS thread for numpy, set before numpy loads: its matrices here are tiny (the tracker's 4x4), torch keeps
# its own --threads rule, and under a memory limit (`ulimit -v`) OpenBLAS's per-thread buffers made it retry
# its allocation for minutes instead of failing (tests/cli/test_process_limits.py).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
