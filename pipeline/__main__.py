import os

# One BLAS thread per process: the command's parallelism is over configurations (Dask workers or
# threads), and OpenBLAS's own threads on top of it oversubscribe the cores (a 576 x 6 by 6 x 528
# product of the hypersurface rays ran 9x slower with two BLAS threads on two busy cores).
# Set before numpy loads; an explicit setting in the environment wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from pipeline.cli import main  # noqa: E402

main()
