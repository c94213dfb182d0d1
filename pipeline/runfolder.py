"""Run folders, stage bookkeeping, atomic outputs and external commands.

``runs/<case>/`` holds one folder per stage (``mesh/``, ``flow/``, ``fibres/``,
``figures/``), ``case.json`` (the resolved config), ``versions.json`` and
``timings.json``. A stage is built in ``<stage>.partial/`` and renamed to
``<stage>/`` only when it succeeded, with ``<stage>/stage.json`` (its input hash)
written last: an interrupted or failed stage leaves nothing that looks complete,
and the next run redoes it. A stage reruns when its input hash changed.
"""

from __future__ import annotations

import csv
import importlib.metadata
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from .config import Case

MARKER = "stage.json"
RUNS_DIR = Path(os.environ.get("HEADBOX_RUNS", "runs"))
PACKAGES = ("numpy", "scipy", "numba", "meshio", "pyvista", "vtk", "gmsh", "matplotlib", "tqdm")


class StageError(RuntimeError):
    """A stage failed; the message says why and where its log is."""


def write_json(path: Path, data) -> None:
    """Write JSON atomically (temporary name, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")
    os.replace(tmp, path)


def write_rows(path: Path, rows: list[dict]) -> None:
    """Write dict rows as CSV (header from the first row's keys)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def openfoam_version() -> str | None:
    exe = shutil.which("simpleFoam")
    if exe is None:
        return None
    try:
        out = subprocess.run(
            ["dpkg-query", "-W", "-f=${Version}", "openfoam"], capture_output=True, text=True
        )
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def versions() -> dict:
    pk = {}
    for name in PACKAGES:
        try:
            pk[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pk[name] = None
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "packages": pk,
        "openfoam": openfoam_version(),
    }


class RunFolder:
    """The run folder of one case."""

    def __init__(self, case: Case, root: Path | None = None):
        self.case = case
        # absolute: OpenFOAM utilities run inside the case folder
        self.root = (Path(root or RUNS_DIR) / case.name).resolve()
        self.root.mkdir(parents=True, exist_ok=True)
        write_json(self.root / "case.json", case.to_dict())
        write_json(self.root / "versions.json", versions())

    def path(self, stage: str) -> Path:
        return self.root / stage

    def is_done(self, stage: str, input_hash: str) -> bool:
        marker = self.path(stage) / MARKER
        if not marker.is_file():
            return False
        try:
            return json.loads(marker.read_text()).get("input_hash") == input_hash
        except (OSError, json.JSONDecodeError):
            return False

    def record_timing(self, stage: str, seconds: float) -> None:
        path = self.root / "timings.json"
        data = json.loads(path.read_text()) if path.is_file() else {}
        data[stage] = round(seconds, 3)
        write_json(path, data)

    @contextmanager
    def stage(self, stage: str, input_hash: str):
        """Build ``stage`` in ``<stage>.partial/``; rename to ``<stage>/`` on success."""
        work = self.root / f"{stage}.partial"
        if work.exists():
            shutil.rmtree(work)
        work.mkdir(parents=True)
        t0 = time.perf_counter()
        try:
            yield work
        except BaseException:
            failed = self.root / f"{stage}.failed"
            if failed.exists():
                shutil.rmtree(failed)
            work.rename(failed)
            raise
        final = self.path(stage)
        if final.exists():
            shutil.rmtree(final)
        os.replace(work, final)
        seconds = time.perf_counter() - t0
        write_json(
            final / MARKER, {"input_hash": input_hash, "seconds": seconds, "finished": time.time()}
        )
        self.record_timing(stage, seconds)
