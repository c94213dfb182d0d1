"""Profile the compiled kernels with Linux ``perf``: run a script, then name its numba code.

``perf`` sees numba's machine code as anonymous JIT memory. This wrapper runs a script
(a benchmark) and, when it ends, writes ``/tmp/perf-<pid>.map``, the address range of
every compiled function of ``fibre_core`` that the run used, which ``perf report``
reads to name them. The numba functions must be compiled in this process (a function
loaded from numba's disk cache has no address table here), so the wrapper points
``NUMBA_CACHE_DIR`` at a fresh temporary folder unless it is set: the profile then
includes the compilation (LLVM's own functions, and most ``memset`` samples), which
``perf report`` lists apart from the kernels.

    perf record -o perf.data python benchmarks/perf_map.py benchmarks/fibre_step.py --steps 500
    perf report -i perf.data --sort sym | grep fibre_core

Inlined functions (``inline="always"``) count towards their caller; to see one apart,
compile it without inlining in a scratch copy.
"""

from __future__ import annotations

import atexit
import os
import runpy
import sys
import tempfile

os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="numba-perf-"))
os.environ.setdefault("OMP_NUM_THREADS", "1")


def _dispatchers():
    """Every numba dispatcher in the loaded ``fibre_core`` modules."""
    from numba.core.registry import CPUDispatcher

    for name, mod in list(sys.modules.items()):
        if not name.startswith("fibre_core") or mod is None:
            continue
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher):
                yield obj


def write_perf_map(path: str | None = None) -> int:
    """Write the perf map of the compiled functions (start, size, name; the size runs to
    the next function). Returns the number of functions named."""
    seen: dict[int, str] = {}
    for disp in _dispatchers():
        for cres in disp.overloads.values():
            lib = cres.library
            module = getattr(lib, "_final_module", None)
            if module is None:
                continue
            for fn in module.functions:
                if fn.is_declaration:
                    continue
                addr = lib.get_pointer_to_function(fn.name)
                if addr:
                    name = fn.name
                    k = name.find("fibre_core")
                    seen[addr] = name[k : k + 90] if k >= 0 else name[:90]
    addrs = sorted(seen)
    path = path or f"/tmp/perf-{os.getpid()}.map"
    ends = addrs[1:] + [addrs[-1] + 0x10000] if addrs else []
    with open(path, "w") as out:
        for a, b in zip(addrs, ends, strict=True):
            out.write(f"{a:x} {min(b - a, 0x100000):x} {seen[a]}\n")
    return len(addrs)


def main() -> None:
    if len(sys.argv) < 2:
        raise SystemExit("usage: python benchmarks/perf_map.py SCRIPT [ARGS ...]")
    script = sys.argv[1]
    sys.argv = sys.argv[1:]
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sys.path.insert(0, repo)
    atexit.register(lambda: print(f"perf map: {write_perf_map()} functions", file=sys.stderr))
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    main()
