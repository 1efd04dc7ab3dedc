"""A small mutation check of the core modules: each mutant is a plausible bug (two joints swapped in a map,
a sign flipped in the update, the reset skipped, ...) applied to the source; the test files that cover that
module are run against it, and the mutant is *killed* when at least one test fails.

    python tools/mutation_check.py                 # every mutant; a table on stdout, exit 1 if one survives
    python tools/mutation_check.py --only swap_eval_hips
    python tools/mutation_check.py --markdown docs/mutation_check.md

The source is restored after every mutant (also on Ctrl-C). Run it on a clean tree: it edits files in place.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str           # file under the repository root
    old: str            # exact source text (must occur once)
    new: str            # what it becomes
    tests: tuple        # test files (or node ids) to run
    what: str           # the bug, in words


MUTANTS = (
    # ---- the state layout (core/state.py)
    Mutant("joint_angles_shifted", "osdbench/core/state.py", "JOINT_ANGLES = slice(6, 66)",
           "JOINT_ANGLES = slice(7, 67)", ("tests/test_state.py",),
           "joint-angle slice off by one (overlaps the quaternion's w)"),
    Mutant("quat_w_index", "osdbench/core/state.py", "_ROOT_QUAT_INDEX = torch.tensor([3, 4, 5, 66])",
           "_ROOT_QUAT_INDEX = torch.tensor([66, 3, 4, 5])", ("tests/test_state.py",),
           "root quaternion read as wxyz instead of xyzw"),
    Mutant("product_update_sign", "osdbench/core/state.py",
           "new_quat = quat_normalize(quat + 0.5 * quat_mul(root_quat(delta), quat))",
           "new_quat = quat_normalize(quat - 0.5 * quat_mul(root_quat(delta), quat))",
           ("tests/test_state.py", "tests/test_features.py"), "root-rotation correction applied with the wrong sign"),
    # ---- joint maps
    Mutant("swap_eval_hips", "osdbench/core/skeleton.py",
           "EVAL_KEYPOINTS = (0, 1, 2, 3, 6, 7, 8,", "EVAL_KEYPOINTS = (0, 6, 2, 3, 1, 7, 8,",
           ("tests/test_joint_maps.py", "tests/test_metrics.py"),
           "left and right hips swapped in the evaluation joints"),
    Mutant("swap_h36m_knees", "osdbench/data/conventions.py",
           '"RightLeg": "r_knee"', '"RightLeg": "l_knee"', ("tests/test_real_loaders.py",),
           "Human3.6M's right knee mapped to our left knee"),
    Mutant("swap_coco_elbows", "osdbench/data/conventions.py",
           '"left_elbow": "l_elbow",\n    "right_elbow": "r_elbow"',
           '"left_elbow": "r_elbow",\n    "right_elbow": "l_elbow"',
           ("tests/test_joint_maps.py", "tests/test_real_loaders.py"), "COCO's elbows swapped"),
    Mutant("smpl_axes", "osdbench/data/trace.py", "SMPL_TO_OURS = np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])",
           "SMPL_TO_OURS = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])", ("tests/test_real_loaders.py",),
           "SMPL's x axis not mirrored into ours"),
    # ---- the Kalman update and the loop's rules (method/loop_rules.py)
    Mutant("update_sign", "osdbench/method/loop_rules.py",
           "return state.product_update(q_pred, matvec(k, innovation))",
           "return state.product_update(q_pred, -matvec(k, innovation))",
           ("tests/test_loop_rules.py",), "Kalman update q + K(-innovation)"),
    Mutant("linear_update_sign", "osdbench/method/loop_rules.py",
           "return state.normalize_root_quat(q_pred + matvec(k, innovation))",
           "return state.normalize_root_quat(q_pred - matvec(k, innovation))",
           ("tests/test_loop_rules.py",), "linear Kalman update with the wrong sign"),
    Mutant("innovation_reversed", "osdbench/method/loop_rules.py", "return obs_c - hq", "return hq - obs_c",
           ("tests/test_loop_rules.py",), "linear innovation H q - obs instead of obs - H q"),
    Mutant("reset_skipped", "osdbench/method/loop_rules.py",
           "reset = (yaw > self.threshold)[:, None] & observed",
           "reset = (yaw > 1e9)[:, None] & observed", ("tests/test_loop_rules.py",),
           "the authors' reset never fires"),
    Mutant("reset_keeps_velocity", "osdbench/method/loop_rules.py",
           "return torch.where(reset, fixed, obs), torch.where(reset, 0.0, qd)",
           "return torch.where(reset, fixed, obs), qd", ("tests/test_loop_rules.py",),
           "the authors' reset does not zero qd"),
    Mutant("ours_reset_skipped", "osdbench/method/loop_rules.py",
           "reset = (angle > self.threshold)[:, None] & observed",
           "reset = (angle > 1e9)[:, None] & observed", ("tests/test_loop_rules.py",), "our reset never fires"),
    Mutant("missing_frame_updates", "osdbench/method/system.py",
           "q_filt = self.innovation.update(f.q_pred, k, innovation * gate)",
           "q_filt = self.innovation.update(f.q_pred, k, innovation)",
           ("tests/test_loop_rules.py",), "a missing observation still updates the state"),
    Mutant("ckf_gain_off_by_one", "osdbench/filters/kalman.py",
           "k = (self.schedule[t] * self.eye)",
           "k = (self.schedule[(t + 1).clamp(max=self.schedule.shape[0] - 1)] * self.eye)",
           ("tests/test_filters.py",), "classical KF gain schedule one step ahead"),
    # ---- the dynamics' parts (simulators/)
    Mutant("double_support_sign", "osdbench/simulators/contacts.py",
           "lam = lam * (1.0 - both * rho.sum(-1, keepdim=True)", "lam = lam * (1.0 + both * rho.sum(-1, keepdim=True)",
           ("tests/test_dynamics_parts.py",), "double-support compensation adds force instead of removing it"),
    Mutant("substep_error_fixed", "osdbench/simulators/integration.py", "if moves and i > 0:",
           "if False and i > 0:", ("tests/test_dynamics_parts.py",),
           "the re-evaluated sub-step rule never re-evaluates the PD error"),
    Mutant("kp_kd_swapped", "osdbench/simulators/pd_gains.py",
           "return gains[:, : state.QD_DIM], gains[:, state.QD_DIM:]",
           "return gains[:, state.QD_DIM:], gains[:, : state.QD_DIM]", ("tests/test_rigid_body.py",),
           "kp and kd halves of the PD head swapped"),
    # ---- metrics (core/metrics.py)
    Mutant("mpjpe_not_root_aligned", "osdbench/core/metrics.py",
           'return joint_errors(pred, gt, "root").mean((-1, -2)) * MM',
           'return joint_errors(pred, gt, "none").mean((-1, -2)) * MM', ("tests/test_metrics.py",),
           "MPJPE without root alignment"),
    Mutant("mm_factor", "osdbench/core/metrics.py", "MM = 1000.0", "MM = 1000.0001",
           ("tests/test_metrics.py",), "metres-to-millimetres factor slightly off"),
)


def run_tests(tests: tuple) -> tuple[bool, str]:
    """(all passed, the first failing test's id)."""
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    failed = re.findall(r"^FAILED (\S+)", res.stdout, flags=re.M)
    if res.returncode == 0:
        return True, ""
    return False, failed[0] if failed else f"(exit {res.returncode}: {res.stdout.strip().splitlines()[-1:]})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="mutant names")
    ap.add_argument("--markdown", default=None, help="also write the table to this file")
    a = ap.parse_args(argv)
    chosen = [m for m in MUTANTS if a.only is None or m.name in a.only]
    rows, survived = [], 0
    for m in chosen:
        path = ROOT / m.path
        src = path.read_text()
        if src.count(m.old) != 1:
            raise SystemExit(f"mutant {m.name}: the text to mutate occurs {src.count(m.old)} times in {m.path}")
        t0 = time.time()
        try:
            path.write_text(src.replace(m.old, m.new))
            passed, killer = run_tests(m.tests)
        finally:
            path.write_text(src)
        survived += passed
        status = "SURVIVED" if passed else "killed"
        rows.append(f"| `{m.name}` | {m.what} | `{m.path}` | {status} | `{killer or '-'}` |")
        print(f"{m.name:26s} {status:9s} {killer}  ({time.time() - t0:.0f} s)", flush=True)
    table = "\n".join(["| mutant | the bug | file | result | first failing test |", "|---|---|---|---|---|", *rows])
    print(f"\n{table}\n\n{len(chosen) - survived} of {len(chosen)} killed")
    if a.markdown:
        Path(a.markdown).write_text(f"# Mutation check\n\n`python tools/mutation_check.py` (each mutant applied "
                                    f"alone; the listed test files run against it).\n\n{table}\n\n"
                                    f"{len(chosen) - survived} of {len(chosen)} killed.\n")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
