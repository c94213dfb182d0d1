"""The fibre time step reproduces its recorded reference runs to round-off (issue 14).

``tests/golden_kernels.py`` recorded every path of the step (rigid and flexible, planar and
3D, linear flow and the structured-mesh interpolator, wall contact with sub-stepping,
turbulent dispersion) before the kernels were restructured; the rewritten kernels must
give the same states to 1e-12 relative (the norm of each array), the same statuses,
contact counts and steps.
"""

import numpy as np
import pytest
from golden_kernels import FIELDS, GOLDEN, record, scenarios

RTOL = 1e-12
SCENARIOS = scenarios()


@pytest.fixture(scope="module")
def golden():
    return np.load(GOLDEN)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_reference_run_reproduced_to_round_off(name, golden):
    st, res = SCENARIOS[name]()
    got = record(st, res)
    exact = ("status", "wall_touches", "steps")
    for k in (*FIELDS, "steps", "max_joint_defect", "max_joint_gap"):
        ref = golden[f"{name}/{k}"]
        new = got[k]
        assert new.shape == ref.shape, (name, k)
        if k in exact:
            np.testing.assert_array_equal(new, ref, err_msg=f"{name}: {k}")
            continue
        fin = np.isfinite(ref)
        np.testing.assert_array_equal(np.isfinite(new), fin, err_msg=f"{name}: {k}")
        if not fin.any():
            continue
        scale = float(np.abs(ref[fin]).max())
        err = float(np.abs(new[fin] - ref[fin]).max())
        rel = err / max(scale, 1e-300)
        assert rel <= RTOL, f"{name}: {k} differs by {rel:.2e} relative"
