"""Real CMU motion capture, retargeted to the proxy character (dataset ``cmu``).

Sources (``tools/gather_cmu.py`` gathers them into one folder with a ``manifest.json``; CMU Graphics Lab
Motion Capture Database): Hahne's BVH releases (31 joints, MotionBuilder and 3dsMax naming; Daz naming),
Reallusion Character Creator BVH (iClone) and NVIDIA's AMP-humanoid ``.npy`` clips. ``mocap_files.py``
reads each file into keypoints in our frame (rig, units, up axis and handedness found from the file,
T-pose and reference frames dropped); the frame rate is the manifest's (some headers are wrong), checked against a
walking pace for walks.

Retargeting (``osdbench data retarget-cmu``): the keypoints are resampled to 25 Hz and set on the floor,
then the proxy's q (T, 67) and per-bone log scales are fitted by the IK of ``ik.py`` with its foot terms
(``dataset.ik_feet``), as for the real datasets (``real.ground_truth``). A clip is excluded, with its reason
in ``reports/cmu_retargeting.md``, when its mean keypoint residual exceeds ``dataset.max_residual_mm``, a
foot goes through the floor (deeper than ``dataset.max_below_floor_mm`` in 5 % of the frames), or the body
is held off the floor longer than ``dataset.max_airborne_s`` (climbing frames, steps: objects the
simulation does not have).

The asset (``assets/cmu_retargeted.npz``) holds q, contacts and the bone scales per clip; keypoints are
the fit's forward kinematics (``ik.keypoints_of``), the observation is drawn at load. Its manifest
(``assets/cmu_manifest.csv``) lists each clip's source, CMU subject, motion kind, licence and split.

"The data used in this project was obtained from mocap.cs.cmu.edu. The database was created with
funding from NSF EIA-0196217."
"""

from __future__ import annotations

import csv
import json
import logging
import time
from importlib import resources
from pathlib import Path

import numpy as np

from osdbench.core.metrics import FOOT_POINTS
from osdbench.core.skeleton import CONTACT_KEYPOINTS
from osdbench.plumbing.registry import DATASETS

from .ik import keypoints_of
from .mocap_files import read_amp, read_bvh
from .schema import DataError, Sequence, bone_offsets, overall_bone_scale
from .windows import interp_rows

log = logging.getLogger("osdbench.data")
FPS = 25.0
ASSET = "cmu_retargeted.npz"
MANIFEST = "cmu_manifest.csv"
#: a walk's root speed outside this range (m/s) means the manifest's frame rate is wrong
WALK_SPEED = (0.5, 2.5)
MANIFEST_COLUMNS = ("name", "cmu", "subject", "split_unit", "split", "kind", "description", "minutes", "residual_mm",
                    "below_floor_mm", "stance_floor_p95_mm", "airborne_s", "rig", "units", "up", "lead_frames",
                    "fps", "fps_header", "walk_speed_mps", "status", "repo", "path", "commit", "repo_license",
                    "license", "seconds")


def _resample_points(p: np.ndarray, fps_in: float, fps_out: float = FPS) -> np.ndarray:
    t_in = np.arange(len(p)) / fps_in
    t_out = np.arange(int(np.floor(t_in[-1] * fps_out)) + 1) / fps_out
    return interp_rows(t_out, t_in, p)


def airborne_seconds(kp: np.ndarray, fps: float, height: float = 0.15) -> float:
    """Longest run (s) with every foot point of both feet higher than ``height`` above the floor."""
    up = kp[:, FOOT_POINTS, 2].min(-1) > height
    best = run = 0
    for u in up:
        run = run + 1 if u else 0
        best = max(best, run)
    return best / fps


def below_floor_p5(kp: np.ndarray) -> float:
    """How far (mm) the lowest foot point is below the floor in the deepest 5 % of frames (a few bad capture
    frames do not exclude a clip; a foot through the floor for 5 % of it does)."""
    return round(1000 * max(0.0, -float(np.percentile(kp[:, FOOT_POINTS, 2].min(-1), 5))), 1)


def walk_speed(kp: np.ndarray, fps: float) -> float:
    """The walking pace of a clip: the 90th percentile of its horizontal root speed (m/s), which start-stop
    clips reach while they walk; a header at twice or half the capture rate doubles or halves it."""
    v = np.linalg.norm(np.diff(kp[:, 0, :2], axis=0), axis=-1) * fps
    return float(np.percentile(v, 90))


def retarget_clip(entry: dict, root: Path, d) -> tuple[Sequence | None, dict]:
    """One manifest entry -> (its sequence, or None when excluded; its report row)."""
    from .conventions import OURS_FOR_CMU_RIG, JointMap
    from .real import ground_truth

    path = root / entry["file"]
    t0 = time.perf_counter()
    if path.suffix == ".npy":
        clip, _ = read_amp(path)
    else:
        clip = read_bvh(path)
    fps = float(entry["fps"])
    pts = _resample_points(clip.points, fps)
    # the floor: the 5th percentile of the lower ankle (the proxy's ankle, foot and toe points lie level in its
    # rest pose, so a planted foot's ankle is on the proxy's floor)
    ankles = [clip.ids.index(foot[0]) for foot in CONTACT_KEYPOINTS]
    pts[..., 2] -= np.percentile(pts[:, ankles, 2].min(-1), 5)
    table = OURS_FOR_CMU_RIG[clip.rig]
    q, kp, contacts, fit = ground_truth(pts, JointMap(tuple(table), table), d, FPS, keep_measured=False)
    name = Path(entry["file"]).stem if entry.get("trial") is None else entry["trial"]
    if entry["rig"] == "daz":
        name = f"{Path(entry['file']).parent.name}{Path(entry['file']).stem}"
    elif entry["rig"] == "amp":
        name = Path(entry["file"]).stem.replace("amp_humanoid_", "amp_")
    speed = walk_speed(kp, FPS) if entry["kind"] == "walk" else None
    row = {"name": name, "cmu": entry["cmu"], "subject": entry["subject"],
           "split_unit": entry.get("split_unit", entry["subject"]), "kind": entry["kind"],
           "description": entry.get("description", ""), "minutes": round(len(q) / FPS / 60, 2),
           "residual_mm": fit["ik_residual_mm"], "rig": clip.rig, "units": clip.units, "up": clip.up,
           "lead_frames": clip.lead_frames, "fps": fps, "fps_header": entry.get("fps_header", fps),
           "walk_speed_mps": None if speed is None else round(speed, 2),
           **{k: entry[k] for k in ("repo", "path", "commit", "repo_license", "license")},
           "below_floor_mm": below_floor_p5(kp), "stance_floor_p95_mm": fit["stance_floor_p95_mm"],
           "airborne_s": round(airborne_seconds(kp, FPS), 2), "seconds": round(time.perf_counter() - t0, 1)}
    reasons = []
    if row["residual_mm"] > float(d.max_residual_mm):
        reasons.append(f"residual {row['residual_mm']} mm > {d.max_residual_mm}")
    if row["below_floor_mm"] > float(d.max_below_floor_mm):
        reasons.append(f"a foot {row['below_floor_mm']} mm through the floor")
    if row["airborne_s"] > float(d.max_airborne_s):
        reasons.append(f"both feet off the floor for {row['airborne_s']} s (climbing or steps)")
    row["status"] = "excluded: " + "; ".join(reasons) if reasons else "kept"
    if speed is not None and not WALK_SPEED[0] <= speed <= WALK_SPEED[1]:  # a flag to read, not a reason
        row["status"] += f" (walks at {speed:.2f} m/s: check the frame rate {fps:g} Hz)"
        log.warning("%s: walks at %.2f m/s at %g Hz; check the frame rate", entry["file"], speed, fps)
    if reasons:
        return None, row
    meta = {"name": name, "subject": row["split_unit"], "cmu_subject": entry["subject"], "action": entry["kind"],
            "source": entry["file"], "residual_mm": row["residual_mm"], "bone_log_scale": fit["bone_log_scale"]}
    return Sequence(q, kp, q.copy(), contacts, FPS, meta), row


def save_asset(path: Path, seqs: list[Sequence]) -> None:
    """q (float32), contacts and the per-clip meta (bone scales) in one compressed npz."""
    from osdbench.plumbing.outputs import atomic_write

    arrays = dict(q=np.concatenate([s.q for s in seqs]).astype(np.float32),
                  contacts=np.concatenate([s.contacts for s in seqs]).astype(np.uint8),
                  lengths=np.array([s.n_frames for s in seqs], dtype=np.int64),
                  meta=np.array(json.dumps([s.meta for s in seqs])))

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)

    atomic_write(path, write)


def load_asset(path: Path) -> list[Sequence]:
    """The asset's clips as sequences (keypoints from q and each clip's bone scales)."""
    try:
        z = np.load(path, allow_pickle=False)
        q, contacts, lengths, meta = z["q"], z["contacts"], z["lengths"], json.loads(str(z["meta"]))
    except (OSError, KeyError, ValueError) as e:
        raise DataError(f"{path}: field 'q/contacts/lengths/meta': not a readable CMU asset ({e}); regenerate "
                        "it with `osdbench data retarget-cmu`") from None
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    seqs = []
    for m, a, b in zip(meta, bounds[:-1], bounds[1:]):
        qi = q[a:b].astype(np.float64)
        seqs.append(Sequence(qi, keypoints_of(qi, m["bone_log_scale"]), qi.copy(),
                             contacts[a:b].astype(np.float64), FPS, m))
    return seqs


def write_manifest(path: Path, rows: list[dict], splits: dict[str, str]) -> None:
    """``cmu_manifest.csv``: one row per clip read (kept or excluded), with its split under the shipped
    dataset config (``split`` is empty for an excluded clip)."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, MANIFEST_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            kept = r["status"].startswith("kept")
            w.writerow({**r, "split": splits.get(str(r["split_unit"]), "train") if kept else ""})


def _manifest_rows(path: Path) -> list[dict]:
    """The rows of a written ``cmu_manifest.csv``, numbers as numbers (what :func:`retarget_clip` returns)."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("minutes", "residual_mm", "below_floor_mm", "stance_floor_p95_mm", "airborne_s", "fps",
                  "fps_header"):
            r[k] = float(r[k])
        r["lead_frames"] = int(r["lead_frames"])
        r["walk_speed_mps"] = float(r["walk_speed_mps"]) if r["walk_speed_mps"] else None
    return rows


def read_sources_manifest(mocap_root: Path) -> list[dict]:
    """The clips of ``mocap_root/manifest.json`` (``tools/gather_cmu.py`` writes it), checked: a non-empty list
    of objects with the fields retargeting reads; one :class:`DataError` line naming the file and field."""
    where = mocap_root / "manifest.json"
    try:
        manifest = json.loads(where.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DataError(f"{where}: not valid JSON ({e}); gather the sources again with `python "
                        "tools/gather_cmu.py`") from None
    if not isinstance(manifest, list) or not manifest or not all(isinstance(e, dict) for e in manifest):
        raise DataError(f"{where}: expected a non-empty list of clips (objects with file, path, rig, fps, subject, "
                        "kind, license); gather the sources with `python tools/gather_cmu.py`")
    for i, entry in enumerate(manifest):
        missing = [k for k in ("file", "rig", "fps", "subject", "kind", "license") if k not in entry]
        if missing:
            raise DataError(f"{where}: clip {i}: field '{missing[0]}': missing; gather the sources with `python "
                            "tools/gather_cmu.py` (it writes the manifest retarget-cmu reads)")
    return manifest


def retarget(mocap_root: Path, out_path: Path, d, only: list[str] | None = None) -> list[dict]:
    """Retarget every clip of ``mocap_root/manifest.json`` (``tools/gather_cmu.py``) and write the asset
    and its manifest; returns one report row per clip (kept or excluded with its reason). ``only``: refit
    just these files (manifest ``file`` names) and keep every other clip of the existing asset as it is."""
    from tqdm import tqdm

    manifest = read_sources_manifest(mocap_root)
    old_rows, old_seqs = {}, {}
    if only:
        unknown = sorted(set(only) - {e["file"] for e in manifest})
        if unknown:
            raise DataError(f"--only: {', '.join(unknown)} not in {mocap_root / 'manifest.json'} (its 'file' names)")
        old_rows = {r["path"] + r["commit"]: r for r in _manifest_rows(out_path.parent / MANIFEST)}
        old_seqs = {s.meta["name"]: s for s in load_asset(out_path)}
    seqs, report = [], []
    for entry in tqdm(manifest, desc="retarget", unit="clip"):
        if only and entry["file"] not in only:
            row = old_rows[entry["path"] + entry["commit"]]
            seq = old_seqs.get(row["name"])
        else:
            seq, row = retarget_clip(entry, mocap_root, d)
            log.info("%s: %s, residual %.1f mm", entry["file"], row["status"], row["residual_mm"])
        report.append(row)
        if seq is not None:
            seqs.append(seq)
    save_asset(out_path, seqs)
    write_manifest(out_path.parent / MANIFEST, report, split_table(d))
    return report


def retargeting_report(rows: list[dict], d, seconds: float, asset: Path, only: list[str] | None = None) -> str:
    """``reports/cmu_retargeting.md``: every clip, kept or excluded with its reason, and the splits."""
    import platform

    import pandas as pd

    df = pd.DataFrame(rows)
    splits = split_table(d)
    kept = df[df.status.str.startswith("kept")].copy()
    kept["split"] = [splits.get(str(u), "train") for u in kept.split_unit]
    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")),
               platform.processor()) if Path("/proc/cpuinfo").exists() else platform.processor()
    how = (f"`osdbench data retarget-cmu` ({seconds / 60:.0f} min on {cpu})" if not only else
           f"`osdbench data retarget-cmu --only` ({len(only)} clips refitted in {seconds / 60:.0f} min on {cpu}; the "
           "others as the previous run fitted them)")
    lines = ["# CMU retargeting", "",
             f"{how}: {len(df)} clips read, {len(kept)} kept "
             f"({kept.minutes.sum():.1f} min at 25 Hz), {len(df) - len(kept)} excluded. Residual: mean distance of the "
             "fitted proxy's keypoints to the matched source joints. Exclusion: residual > "
             f"{d.max_residual_mm:g} mm, a foot > {d.max_below_floor_mm:g} mm through the floor in 5 % of the "
             f"frames (below floor: that depth), or both feet "
             f"> 15 cm off the floor for > {d.max_airborne_s:g} s (support the simulation does not have). Walks whose "
             f"pace (90th percentile of the root's horizontal speed) is outside {WALK_SPEED[0]}-{WALK_SPEED[1]} "
             "m/s "
             "are flagged: a header at twice or half the capture rate shows there.", "",
             "## Splits (by CMU subject)", "", "| split | clips | minutes | subjects | kinds |",
             "|---|---|---|---|---|"]
    for name in ("train", "val", "test"):
        part = kept[kept.split == name]
        units, kinds = (", ".join(sorted(map(str, set(part[c])))) for c in ("split_unit", "kind"))
        lines.append(f"| {name} | {len(part)} | {part.minutes.sum():.1f} | {units} | {kinds} |")
    lines += ["", "## Clips", "", "| clip | CMU | kind | rig | units | up | lead frames | fps (header) | walk m/s "
              "| min | residual mm | below floor mm | stance floor p95 mm | airborne s | status |", "|" + "---|" * 15]
    for r in rows:
        lines.append(f"| {r['name']} | {r['cmu']} | {r['kind']} | {r['rig']} | {r['units']} | {r['up']} | "
                     f"{r['lead_frames']} | {r['fps']:g} ({r['fps_header']:g}) | {r['walk_speed_mps'] or ''} | "
                     f"{r['minutes']} | {r['residual_mm']} | {r['below_floor_mm']} | {r['stance_floor_p95_mm']} | "
                     f"{r['airborne_s']} | {r['status']} |")
    lines += ["", f"Asset: `{asset.name}`, {asset.stat().st_size / 2**20:.1f} MiB; manifest `{MANIFEST}` beside it."]
    return "\n".join(lines) + "\n"


def asset_path() -> Path:
    return Path(str(resources.files("osdbench.data") / "assets" / ASSET))


def split_table(d) -> dict[str, str]:
    """Split unit (CMU subject, or a group such as the salsa couple ``60+61``) -> train / val / test."""
    table = {str(u): "test" for u in d.test_subjects}
    both = sorted(set(table) & {str(u) for u in d.val_subjects})
    if both:
        raise DataError(f"dataset.val_subjects: {', '.join(both)} also in dataset.test_subjects; a subject is in "
                        "one split only")
    table.update({str(u): "val" for u in d.val_subjects})
    return table


def _splits(seqs: list[Sequence], d) -> list[str]:
    """Each clip's split: ``dataset.test_clips`` (a list) overrides the subject split (those clips test,
    the rest train); ``dataset.evaluate_on: val`` makes the validation subjects the evaluation split
    ("test" to the loaders) and drops the test subjects, for choosing settings without the test split."""
    names = [s.meta["name"] for s in seqs]
    if d.test_clips is not None:
        wanted = [str(c) for c in d.test_clips]
        unknown = [c for c in wanted if c not in names]
        if unknown:
            raise DataError(f"dataset.test_clips: unknown clip(s) {', '.join(unknown)}; `osdbench data show "
                            "dataset=cmu` lists the shipped clips")
        return ["test" if n in wanted else "train" for n in names]
    table = split_table(d)
    units = {s.meta["subject"] for s in seqs}
    unknown = [str(u) for u in list(d.test_subjects) + list(d.val_subjects) if str(u) not in units]
    if unknown:
        raise DataError(f"dataset.test_subjects/val_subjects: unknown subject(s) {', '.join(unknown)}; the "
                        f"shipped ones are {', '.join(sorted(units))}")
    split = [table.get(s.meta["subject"], "train") for s in seqs]
    if str(d.evaluate_on) == "val":
        return ["test" if x == "val" else None if x == "test" else x for x in split]
    return ["test" if x == "test" else None if x == "val" else x for x in split]


def training_clips(seqs: list[Sequence], d) -> list[Sequence]:
    """The clips of the training subjects (``dataset`` config ``d``'s splits), without observation draws."""
    return [s for s, split in zip(seqs, _splits(seqs, d)) if split == "train"]


@DATASETS.register("cmu")
def cmu(cfg) -> list[Sequence]:
    """The shipped retargeted clips with a TRACE-like observation (seeded per clip), split by subject
    (``dataset.test_subjects`` / ``val_subjects``, the rest train; see :func:`_splits`).
    ``dataset.train_draws``: independent observation draws per training clip (each its own sequence,
    ``<name>~<k>``, ``meta["draw"] = k``; ``dataset.draw_schedule`` says whether an epoch trains on all of them or
    on one: :class:`osdbench.data.datamodule.MotionDataModule`); ``dataset.eval_draws`` the same for the
    evaluation clips (scores then average over the draws)."""
    from omegaconf import OmegaConf

    from . import observation as obs_model

    path = asset_path()
    if not path.exists():
        raise DataError(f"{path}: file not found; regenerate it with `osdbench data retarget-cmu` (the clips "
                        "gathered by tools/gather_cmu.py)")
    ocfg = OmegaConf.to_container(cfg.observation, resolve=True)
    seqs = load_asset(path)
    splits = _splits(seqs, cfg.dataset)
    draws = int(cfg.dataset.train_draws)
    eval_draws = int(cfg.dataset.get("eval_draws", 1))
    subject = obs_model.scored_skeleton(cfg) == "subject"
    rng = np.random.default_rng(int(cfg.dataset.seed))
    out = []
    for s, split in zip(seqs, splits):
        first = int(rng.integers(1 << 62))  # drawn for every clip, so a clip's observation never depends on the split
        if split is None:
            continue
        bones = bone_offsets(s.meta) if subject else None
        for k in range(draws if split == "train" else eval_draws):
            gen = np.random.default_rng(first if k == 0 else [first, k])
            obs, cam = obs_model.observe(s.q, gen, s.fps, ocfg, keypoints=s.keypoints, scored_bones=bones,
                                         bone_scale=overall_bone_scale(s.meta))
            seq = s if k == 0 else Sequence(s.q, s.keypoints, obs, s.contacts, s.fps, dict(s.meta))
            seq.observation, seq.valid = obs, cam.pop("valid", None)
            seq.meta.update(cam, split=split, draw=k)
            if k:
                seq.meta["name"] = f"{s.meta['name']}~{k}"
            out.append(seq)
    return out


def _asset_digest() -> str:
    import hashlib

    return hashlib.sha256(asset_path().read_bytes()).hexdigest()[:16] if asset_path().exists() else "missing"


cmu.cacheable = True
cmu.source_digest = _asset_digest
