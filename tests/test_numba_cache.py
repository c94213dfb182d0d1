"""numba's cache is keyed by the sources of the whole fibre_core package."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _cache_dir(tree: Path) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(tree)
    out = subprocess.run(
        [sys.executable, "-c", "import fibre_core, numba; print(numba.config.CACHE_DIR)"],
        env=env, cwd=tree, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return out.stdout.strip()


def test_editing_any_module_of_the_package_changes_the_kernel_cache(tmp_path):
    # numba itself checks only a kernel's own module: a kernel that inlined the drag
    # table of drag.py would otherwise be loaded stale after drag.py changed
    tree = tmp_path / "tree"
    shutil.copytree(
        ROOT / "fibre_core", tree / "fibre_core", ignore=shutil.ignore_patterns("__pycache__")
    )
    before = _cache_dir(tree)
    assert before.startswith(str(tree / "fibre_core" / "__pycache__" / "numba-"))
    assert _cache_dir(tree) == before  # stable for the same sources
    drag = tree / "fibre_core" / "drag.py"
    drag.write_text(drag.read_text().replace("[0.1, 0.0, 24.0, 0.0]", "[0.1, 0.0, 24.5, 0.0]"))
    assert _cache_dir(tree) != before


def test_a_population_of_one_kind_compiles_only_its_own_kernel():
    # the fused step takes None for an absent kind, which numba prunes at compile time:
    # a rigid population never compiles the flexible step (most of the cold compile)
    from numba import types

    from fibre_core import FibreProperties, release, simulate
    from fibre_core.flows import simple_shear
    from fibre_core.fused_step import advance_block

    props = FibreProperties(25e-6, 1500.0, 1e-6, 1000.0)
    for kind in ("rigid", 2.6e-14):
        st = release(props, np.zeros((1, 3)), 0.3, 8 * props.diameter, kind)
        simulate(st, simple_shear(10.0), dt=1e-5, t_end=1e-4)
    switches = {tuple(sig[7:9]) for sig in advance_block.signatures}
    assert (types.boolean, types.none) in switches  # rigid only
    assert (types.none, types.boolean) in switches  # flexible only
