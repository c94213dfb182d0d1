import os

os.environ.setdefault("WM_PROJECT_DIR", "/usr/share/openfoam")
os.environ.setdefault("OMP_NUM_THREADS", "1")
# make test runs the suite in one process per core (pytest-xdist): an MPI rank waiting for
# its partner then yields its core to the other test process instead of spinning on it
# (the same results; Open MPI only does this by itself when it sees more ranks than cores)
os.environ.setdefault("OMPI_MCA_mpi_yield_when_idle", "1")
