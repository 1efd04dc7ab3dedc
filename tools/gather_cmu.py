"""Gather the CMU motion capture clips that osdbench may ship into one folder with a manifest.

Sources (each a git clone at a pinned commit; the data is CMU Graphics Lab motion capture, whose terms
allow use in research and commercial work and inclusion in products, not resale):

* ``shared/data/mocap`` of this project (15 clips, its own manifest.json: Hahne BVH 31-joint rigs, AMP npy);
* GitHub ``papagina/Auto_Conditioned_RNN_motion`` (MIT): ``train_data_bvh/{salsa,indian,martial}/*.bvh``,
  Hahne's Daz-friendly release (``hip/abdomen/chest``, centimetres, Y up, no toes);
* GitHub ``DragonForgedTheArtist/IClone-CMU-Mocap`` (no licence file; the data is CMU's):
  ``All_BVH/subjects/00S/00S_TT.bvh``, CMU subjects 1-7 retargeted to Reallusion's Character Creator rig
  (``CC_Base_*``, centimetres, 60 fps), with the CMU database listing ``CMU data.csv`` (description and
  capture rate per trial).

A CMU trial found in more than one source is kept once (the shared folder's copy first). Files that a
clone lists but does not hold (large files left out of a shallow copy) are skipped with their count.

    python tools/gather_cmu.py --out data/cmu_sources \\
        --acrnn /path/to/Auto_Conditioned_RNN_motion --iclone /path/to/IClone-CMU-Mocap

writes ``data/cmu_sources/{files..., manifest.json, licenses/}``; then
``osdbench data retarget-cmu --mocap-root data/cmu_sources`` builds the package asset from it.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import shutil
import subprocess
from pathlib import Path

CMU_TERMS = "CMU mocap terms (free for research and commercial use; no direct resale)"
ACRNN = {"repo": "papagina/Auto_Conditioned_RNN_motion", "license": "MIT (licenses/acRNN-LICENSE-MIT.txt)"}
ICLONE = {"repo": "DragonForgedTheArtist/IClone-CMU-Mocap",
          "license": "no licence file; the motion is CMU's, converted from the AMC files (README)"}
#: acRNN folder -> (CMU subject(s), kind, capture rate, what the subject id rests on). The repository does not
#: name the trials; its readme gives the rates (salsa 60 Hz although every header says 120).
ACRNN_FOLDERS = {
    "salsa": ("60+61", "dance", 60.0, "CMU subjects 60 and 61 are the salsa couple (15 trials each, 60 Hz); "
              "files 01-15 and 16-30 have pairwise equal lengths, one partner each"),
    "indian": ("94", "dance", 120.0, "CMU subject 94 is the Indian-dance subject (inferred; not named there)"),
    "martial": ("acrnn-martial", "martial arts", 120.0, "CMU subject not named in the repository"),
}
#: words of a CMU description -> our motion kind (first match wins)
KIND_WORDS = (("basketball", "sports"), ("dribble", "sports"), ("swordplay", "martial arts"),
              ("punch", "martial arts"), ("cartwheel", "acrobatics"), ("flip", "acrobatics"), ("dance", "dance"),
              ("jump", "jump"), ("hop", "jump"), ("playground", "climb / playground"),
              ("climb", "climb / playground"), ("run", "run"),
              ("jog", "run"), ("walk", "walk"), ("bend", "everyday"), ("wash", "everyday"))


def kind_of(description: str) -> str:
    d = description.lower()
    return next((kind for word, kind in KIND_WORDS if word in d), "other")


def _git(clone: Path, *args: str, binary: bool = False):
    out = subprocess.run(["git", "-C", str(clone), *args], capture_output=True, check=True)
    return out.stdout if binary else out.stdout.decode()


def _blob(clone: Path, commit: str, path: str) -> bytes | None:
    try:
        return _git(clone, "show", f"{commit}:{path}", binary=True)
    except subprocess.CalledProcessError:
        return None  # listed in the tree, not held by this clone


def _write(out: Path, rel: str, data: bytes) -> dict:
    dest = out / rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_bytes(data)
    return {"file": rel, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def _bvh_header(data: bytes) -> tuple[int, float]:
    text = data[: data.index(b"MOTION") + 200].decode(errors="replace").splitlines()
    line = next(i for i, s in enumerate(text) if s.strip() == "MOTION")
    return int(text[line + 1].split(":")[1]), float(text[line + 2].split(":")[1])


def shared_entries(shared: Path, out: Path) -> list[dict]:
    entries = []
    for e in json.loads((shared / "manifest.json").read_text()):
        data = (shared / e["file"]).read_bytes()
        rig = ("amp" if e["format"].startswith("NPY") else
               "hahne_3dsmax" if "3dsmax" in e["file"] else "hahne_mb2010")
        trial = e["cmu"] if rig != "amp" else None
        subject = trial.split("_")[0].lstrip("0") if trial else "amp"
        entries.append({**_write(out, "shared/" + e["file"], data), "rig": rig, "repo": e["repo"],
                        "path": e["path"], "commit": e["commit"], "repo_license": e["repo_license"],
                        "cmu": e["cmu"], "trial": trial, "subject": subject, "description": e.get("desc", ""),
                        "kind": kind_of(e.get("desc", "") + " " + e.get("kind", "")), "fps": float(e["fps"]),
                        "fps_header": float(e["fps"]),
                        "lead_frames": int(bool(e.get("first_frame_is_synthetic_tpose"))),
                        "license": CMU_TERMS})
    return entries


def acrnn_entries(clone: Path, out: Path) -> tuple[list[dict], int]:
    commit = _git(clone, "rev-parse", "HEAD").strip()
    entries, missing = [], 0
    for path in sorted(_git(clone, "ls-tree", "-r", "--name-only", commit, "train_data_bvh").split()):
        folder, name = Path(path).parent.name, Path(path).name
        if folder not in ACRNN_FOLDERS:
            continue
        data = _blob(clone, commit, path)
        if data is None:
            missing += 1
            continue
        subject, kind, fps, basis = ACRNN_FOLDERS[folder]
        n = int(Path(name).stem)
        if folder == "salsa":
            subject = "60" if n <= 15 else "61"
            basis = ACRNN_FOLDERS["salsa"][3] + f" (which file is which partner is not documented; read as {subject})"
        entries.append({**_write(out, f"acrnn/{folder}/{name}", data), "rig": "daz", "repo": ACRNN["repo"],
                        "path": path, "commit": commit, "repo_license": ACRNN["license"],
                        "cmu": f"{folder} {n:02d} (subject {subject})", "trial": None, "subject": subject,
                        "split_unit": "60+61" if folder == "salsa" else subject, "subject_basis": basis,
                        "description": f"{folder} (acRNN train_data_bvh/{folder})", "kind": kind, "fps": fps,
                        "fps_header": round(1 / _bvh_header(data)[1], 3), "lead_frames": 0, "license": CMU_TERMS})
    return entries, missing


def iclone_entries(clone: Path, out: Path) -> tuple[list[dict], int]:
    commit = _git(clone, "rev-parse", "HEAD").strip()
    listing = {(int(r["Subject"]), int(r["Trial #"])): r
               for r in csv.DictReader(io.StringIO(_git(clone, "show", f"{commit}:CMU data.csv")))}
    entries, missing = [], 0
    for path in sorted(_git(clone, "ls-tree", "-r", "--name-only", commit, "All_BVH/subjects").split()):
        if not path.endswith(".bvh"):
            continue
        data = _blob(clone, commit, path)
        if data is None:
            missing += 1
            continue
        s, t = (int(v) for v in Path(path).stem.split("_"))
        row = listing[(s, t)]
        entries.append({**_write(out, f"iclone/{Path(path).name}", data), "rig": "iclone", "repo": ICLONE["repo"],
                        "path": path, "commit": commit, "repo_license": ICLONE["license"], "cmu": f"{s:02d}_{t:02d}",
                        "trial": f"{s:02d}_{t:02d}", "subject": str(s), "description": row["Motion Description"],
                        "kind": kind_of(row["Motion Description"]), "fps": round(1 / _bvh_header(data)[1], 3),
                        "fps_header": round(1 / _bvh_header(data)[1], 3), "fps_captured": float(row["framerate"]),
                        "lead_frames": 0, "license": CMU_TERMS})
    return entries, missing


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("data/cmu_sources"))
    ap.add_argument("--shared", type=Path, default=Path("../shared/data/mocap"))
    ap.add_argument("--acrnn", type=Path, help="a clone of papagina/Auto_Conditioned_RNN_motion")
    ap.add_argument("--iclone", type=Path, help="a clone of DragonForgedTheArtist/IClone-CMU-Mocap")
    a = ap.parse_args()
    if a.out.exists():
        shutil.rmtree(a.out)
    (a.out / "licenses").mkdir(parents=True)
    entries = shared_entries(a.shared, a.out)
    for lic in (a.shared / "licenses").glob("*.txt"):
        shutil.copy(lic, a.out / "licenses" / lic.name)
    skipped = {}
    if a.acrnn:
        more, skipped["acrnn"] = acrnn_entries(a.acrnn, a.out)
        entries += more
        (a.out / "licenses" / "acRNN-LICENSE-MIT.txt").write_bytes(_blob(a.acrnn, "HEAD", "LICENSE"))
    if a.iclone:
        more, skipped["iclone"] = iclone_entries(a.iclone, a.out)
        seen = {e["trial"] for e in entries if e["trial"]}
        dup = [e for e in more if e["trial"] in seen]
        entries += [e for e in more if e["trial"] not in seen]
        skipped["iclone duplicates of shared trials"] = len(dup)
    (a.out / "manifest.json").write_text(json.dumps(entries, indent=1) + "\n")
    print(f"{len(entries)} clips -> {a.out}/manifest.json; skipped: {skipped}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
