"""One BLAS thread per test process, as the CLI sets it (pipeline/cli/__init__.py): set before numpy loads."""

import os

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
