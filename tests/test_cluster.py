"""The Slurm scripts of cluster/ (docs/cluster.md).  This machine has no Slurm: the scripts are
checked by bash -n, their #SBATCH directives against sbatch's options and formats, and the
array script is run as Slurm would run it (SLURM_ARRAY_TASK_ID, SLURM_SUBMIT_DIR set), on a
two-run study of the ring, then as the summary job."""

import json
import os
import re
import subprocess

import pytest

from conftest import ROOT

SCRIPTS = sorted((ROOT / "cluster").glob("*.sbatch"))
# sbatch long options these scripts may use, with the format of their values
OPTIONS = {"job-name": r"[\w.-]+", "nodes": r"\d+(-\d+)?", "ntasks": r"\d+", "cpus-per-task": r"\d+",
           "mem-per-cpu": r"\d+[KMGT]?", "mem": r"\d+[KMGT]?", "time": r"(\d+-)?\d{1,2}:\d{2}:\d{2}",
           "output": r"[\w.%-]+", "error": r"[\w.%-]+", "array": r"\d+(-\d+)?(%\d+)?",
           "partition": r"[\w-]+", "account": r"[\w-]+",
           # --signal=[{R|B}:]<sig_num>[@sig_time]: the signal by number or name, seconds before the limit
           "signal": r"([RB]:)?(\d+|[A-Z]+)(@\d+)?"}


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_script_syntax_and_directives(script):
    assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
    lines = script.read_text().splitlines()
    assert lines[0] == "#!/usr/bin/env bash"
    directives = [ln for ln in lines if ln.startswith("#SBATCH")]
    assert directives
    first_command = next(i for i, ln in enumerate(lines) if ln and not ln.startswith("#"))
    # sbatch stops reading directives at the first command
    assert all(lines.index(d) < first_command for d in directives)
    for d in directives:
        m = re.fullmatch(r"#SBATCH --([\w-]+)=(\S+)", d)
        assert m and m.group(1) in OPTIONS, d
        assert re.fullmatch(OPTIONS[m.group(1)], m.group(2)), d


SPEC = f'''
[study]
name = "ring_array"
[[base]]
label = "ring"
scenes = {{ buckle = "{ROOT / 'cases' / 'ring_external.toml'}" }}
[[sweep]]
"materials.wall.kappa_over_mu" = [10.0, 20.0]
[[report]]
name = "p_end_kPa"
run = "buckle"
quantity = "pressure_kPa"
how = "last"
'''


@pytest.mark.slow
def test_array_tasks_then_summary(tmp_path):
    """Tasks 0 and 1 each run one scene; the summary job finds both finished (resumed, nothing
    run again) and writes sweep.json with both designs."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    env = {**os.environ, "SLURM_SUBMIT_DIR": str(ROOT), "OUT": str(tmp_path / "out")}
    script = str(ROOT / "cluster" / "sweep_array.sbatch")
    for task in (0, 1):
        proc = subprocess.run(["bash", script, str(spec)], env={**env, "SLURM_ARRAY_TASK_ID": str(task)},
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout.strip().splitlines()[-1])["status"] == "stopped"
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "out" / "runs").glob("*/sidecar.json")}
    assert len(stamps) == 2
    proc = subprocess.run(["bash", script, str(spec), "summary"], env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert summary["runs"] == 2 and len(summary["designs"]) == 2
    assert all(d["runs"]["buckle"]["status"] == "stopped" for d in summary["designs"])
    assert {d["materials.wall.kappa_over_mu"] for d in summary["designs"]} == {10.0, 20.0}
    # nothing ran twice: the summary job reused both task folders as they were
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "out" / "runs").glob("*/sidecar.json")} == stamps
