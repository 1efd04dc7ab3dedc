"""``refine_end_to_end/*``: the wall time a user waits for ``osdbench refine`` (start-up, IK, both passes,
the files, ``--view``'s GIF and page), run as a command on Human3.6M-17 joints made from a shipped CMU clip.

* ``refine_end_to_end/103_frames``: 103 frames (about 4 s at 25 Hz, the size of the README's example);
* ``refine_end_to_end/1500_frames_view``: a 1-minute recording (1,500 frames, the clip played forward and
  back) with ``--view``.

Not in the default parts (a minute or more a repeat): ``osdbench bench --parts refine_e2e``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: (row name, frames, with --view)
CASES = (("refine_end_to_end/103_frames", 103, False), ("refine_end_to_end/1500_frames_view", 1500, True))


def recording(frames: int) -> np.ndarray:
    """(frames, 17, 3) Human3.6M joints in metres: the longest shipped CMU walk's ground truth, played forward
    and back as long as needed (a continuous motion, no jump at the turns)."""
    from osdbench.data.cmu import asset_path, load_asset
    from osdbench.data.conventions import H36M17

    walks = [s for s in load_asset(asset_path()) if s.meta.get("action") == "walk"]
    kp = max(walks, key=lambda s: s.n_frames).keypoints[::max(1, round(walks[0].fps / 25))]
    joints = H36M17.from_keypoints(kp)  # in Human3.6M's order (right leg first), as its files hold them
    tiled = np.concatenate([joints, joints[::-1]] * (frames // (2 * len(joints)) + 1))
    return tiled[:frames]


def bench_refine_end_to_end(rows: list[dict], repeats: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for name, frames, view in CASES:
            inp = Path(tmp) / f"{frames}.npz"
            np.savez(inp, joints3d=recording(frames))
            command = [sys.executable, "-m", "osdbench.cli", "refine", str(inp), "-o", str(Path(tmp) / f"out{frames}"),
                       *(["--view"] if view else [])]
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                subprocess.run(command, check=True, capture_output=True)
                times.append(time.perf_counter() - t0)
            rows.append({"name": name, "size": "shipped", "batch": 1, "torch_threads": None, "unit": "s",
                         "median": float(np.median(times)), "p95": float(np.percentile(times, 95))})
