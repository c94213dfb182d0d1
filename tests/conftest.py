import os

os.environ.setdefault("WM_PROJECT_DIR", "/usr/share/openfoam")
os.environ.setdefault("OMP_NUM_THREADS", "1")
