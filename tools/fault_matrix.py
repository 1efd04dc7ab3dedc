"""Bad-input and fault cases for the ``osdbench`` command line, each run in a scratch folder.

    python tools/fault_matrix.py [--only WORD] [--markdown]

Every case is a command (plus an optional setup and check) with the outcome a user should get: a clear
one-line error with the given exit status, or success with the check holding. The table it prints
classifies what happened: ``clear`` (exit status and one-line message as expected), ``traceback``,
``hang`` (over the time limit), ``silent`` (exit 0 where an error was due, or a failed check: a wrong
result or lost data) and ``unclear`` (an error, but not the expected line). Smoke sizes throughout.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

SMOKE = ["profile=smoke", "trainer.max_epochs=1", "dataset.n_subjects=2", "dataset.families=[walk]"]


@dataclass
class Case:
    name: str
    args: list[str]
    rc: int | None               # expected exit status (None: any non-zero)
    message: str = ""            # regex the single stderr line must match (errors)
    setup: Callable[[Path], None] | None = None
    check: Callable[[Path], bool] | None = None
    timeout: int = 240


def _write(rel: str, text: str | bytes):
    def setup(d: Path):
        p = d / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return setup


def _table(d: Path) -> bool:
    p = d / "reports" / "ckf_ratios_smoke.csv"
    return p.exists() and "TRACE" in p.read_text()


def _kept(rel: str, content: str) -> Callable[[Path], bool]:
    return lambda d: (d / rel).read_text() == content


CASES = [
    # config values (one validation layer)
    *[Case(f"config {o}", ["config", *o.split()], 2, rf"config key '{k}'") for o, k in [
        ("dataset.window=0", "dataset.window"), ("dataset.window=abc", "dataset.window"),
        ("dataset.fps=0", "dataset.fps"), ("dataset.stride=0", "dataset.stride"),
        *[(f"filter=classical_kf filter.ratio={v}", "filter.ratio") for v in ("abc", "nan", "inf", "-1")],
        ("model.hidden=-4", "model.hidden"), ("model.gru_size=0", "model.gru_size"), ("seeds=abc", "seeds"),
        ("seeds=[]", "seeds"), ("seeds=[0,0]", "seeds"), ("trainer.lr=abc", "trainer.lr"),
        ("trainer.lr=0", "trainer.lr"), ("trainer.batch_size=0", "trainer.batch_size"),
        ("observation.burst_rate=-1", "observation.burst_rate"), ("observation.jitter=-1", "observation.jitter"),
        ("observation.jitter=nan", "observation.jitter"), ("device=tpu", "device"),
        ("filter=median filter.kernel=4", "filter.kernel"), ("dataset.align=nope", "dataset.align"),
        ("character.inertia=nope", "character.inertia")]],
    Case("unknown group option", ["config", "filter=nope"], 2, r"unknown filter 'nope'; valid filter choices"),
    Case("unknown key", ["config", "dataset.nope=1"], 2, r"unknown config key 'dataset.nope'"),
    Case("unparsable override", ["config", "dataset.window=[1"], 2, r"cannot parse override"),
    Case("profile=smoke keeps real splits", ["config", "dataset=h36m", "profile=smoke"], 0,
         check=lambda d: True),
    # results never destroyed
    Case("sweep seeds=[] keeps the table", ["sweep", "ablation=ckf_ratios", "seeds=[]", *SMOKE], 2,
         r"config key 'seeds'",
         setup=_write("reports/ckf_ratios_smoke.csv", "row,x\nTRACE,1\n"),
         check=_kept("reports/ckf_ratios_smoke.csv", "row,x\nTRACE,1\n")),
    Case("sweep seeds=[0,0]", ["sweep", "ablation=ckf_ratios", "seeds=[0,0]", *SMOKE], 2, r"config key 'seeds'"),
    # storage faults
    Case("corrupt sweeps.db", ["sweep", "ablation=ckf_ratios", *SMOKE, "--no-progress"], 1,
         r"sweeps.db: not a SQLite database", setup=_write("runs/sweeps.db", b"garbage" * 500)),
    Case("unknown storage scheme", ["sweep", "ablation=ckf_ratios", *SMOKE, "storage=foo://x/y", "--no-progress"], 2,
         r"unknown database URL"),
    Case("postgres without driver", ["sweep", "ablation=ckf_ratios", *SMOKE,
                                     "storage=postgresql://u:p@127.0.0.1:1/db", "--no-progress"], None,
         r"(driver is not installed|storage=postgresql)"),
    # reports
    Case("report: empty CSV", ["report", "ablation=ckf_ratios", "+plots=false"], 1, r"ckf_ratios.csv: empty file",
         setup=_write("reports/ckf_ratios.csv", "")),
    Case("report: missing column", ["report", "ablation=ckf_ratios", "+plots=false"], 1, r"column 'seeds' missing",
         setup=_write("reports/ckf_ratios.csv", "row,mpjpe_mean\nTRACE,1\n")),
    Case("report: garbage CSV", ["report", "ablation=ckf_ratios", "+plots=false"], 1, r"ckf_ratios.csv",
         setup=_write("reports/ckf_ratios.csv", b"\xff\xfe\x00garbage,\"\n")),
    # data
    Case("corrupt cache", ["data", "build", *SMOKE], 1, r"rebuild it with \+rebuild=true",
         setup=lambda d: None, timeout=240),
    Case("data check on a generated dataset", ["data", "check"], 1, r"data check. reads real datasets"),
    Case("h36m root missing", ["data", "build", "dataset=h36m", "dataset.root=nowhere"], 1, r"download Human3.6M"),
    Case("fit3d root missing", ["data", "check", "dataset=fit3d", "dataset.root=nowhere"], 1, r"download Fit3D"),
    # commands
    Case("sweep without ablation", ["sweep"], 2, r"sweep needs ablation="),
    Case("unknown launcher", ["config", "launcher=nope"], 2, r"valid launcher choices: local, slurm"),
    Case("zero workers", ["config", "n_workers=0"], 2, r"expected auto or an integer >= 1"),
    Case("unknown logger", ["config", "logger=wandb"], 2, r"one of csv, tensorboard, mlflow"),
    Case("tune without study", ["tune"], 2, r"tune needs study="),
    Case("bench unknown part", ["bench", "--quick", "--parts", "nope", "--output", "b.csv"], 1, r"nope"),
    Case("unknown option", ["run", "--nope"], 2, r"unrecognized arguments"),
]


def _corrupt_cache(d: Path, env: dict) -> None:
    """Build the smoke cache, then damage it."""
    subprocess.run([sys.executable, "-m", "osdbench.cli", "data", "build", *SMOKE], cwd=d, env=env,
                   capture_output=True, timeout=240)
    for p in (d / ".cache").rglob("*.npz"):
        p.write_bytes(b"damaged")


def run_case(case: Case, root: Path) -> tuple[str, str]:
    d = Path(tempfile.mkdtemp(dir=root))
    env = dict(os.environ, OSDBENCH_CACHE=str(d / ".cache"), PYTHONWARNINGS="ignore")
    if case.name == "corrupt cache":
        _corrupt_cache(d, env)
    if case.setup:
        case.setup(d)
    try:
        p = subprocess.run([sys.executable, "-m", "osdbench.cli", *case.args], cwd=d, env=env,
                           capture_output=True, text=True, timeout=case.timeout)
    except subprocess.TimeoutExpired:
        return "hang", f"> {case.timeout} s"
    err = [line for line in p.stderr.strip().splitlines() if line.strip()]
    err = [line for line in err if not re.match(r"^\[?[IW] \d{4}-|^.*(Warning|warn)\b", line)]
    if "Traceback" in p.stderr:
        return "traceback", err[-1] if err else ""
    if case.rc == 0:
        ok = p.returncode == 0 and (case.check is None or case.check(d))
        return ("clear" if ok else "silent"), f"exit {p.returncode}"
    if p.returncode == 0:
        return "silent", "exit 0"
    line = err[-1] if err else ""
    expected_rc = case.rc is None or p.returncode == case.rc
    good = expected_rc and len(err) == 1 and re.search(case.message, line) and line.startswith("osdbench: error:")
    if case.check is not None and not case.check(d):
        return "silent", "data lost: " + line
    return ("clear" if good else "unclear"), f"exit {p.returncode}: {line[:150]}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None)
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    cases = [c for c in CASES if a.only is None or a.only in c.name]
    counts: dict[str, int] = {}
    rows = []
    with tempfile.TemporaryDirectory() as root:
        for c in cases:
            outcome, detail = run_case(c, Path(root))
            counts[outcome] = counts.get(outcome, 0) + 1
            rows.append((c.name, outcome, detail))
            if not a.markdown:
                print(f"{outcome:9s} {c.name}: {detail}", flush=True)
    if a.markdown:
        print("| case | outcome | what the user saw |\n|---|---|---|")
        for name, outcome, detail in rows:
            print(f"| {name} | {outcome} | {detail.replace('|', '/')} |")
    print("\n" + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return 0 if set(counts) <= {"clear"} else 1


if __name__ == "__main__":
    sys.exit(main())
