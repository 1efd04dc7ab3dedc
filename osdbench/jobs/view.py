"""``osdbench view OUTPUT.npz``: see a refined recording.

Writes, beside the output (or at ``-o``):

* ``<name>.gif``: an animation of the input (grey) and refined (blue) skeletons over the ground plane, each
  foot red while it is in contact (the paper's rule, ``osdbench/data/contacts.py``), and a time bar;
* ``<name>.html``: one self-contained page (its script inline, nothing loaded from the network) with the same
  scene in 3D: drag to turn it, play / pause, a scrub bar, and per-frame MPJPE of both skeletons when a
  ground truth is given (``--truth``: an ``.npz`` with ``keypoints`` (T, 26, 3) on the same frames).

The page keeps its state in ``window.osdbenchView`` (``frame``, ``playing``, ``setFrame(i)``,
``projected(which)``: the skeleton's 26 points on the canvas), which the browser test reads.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from osdbench.core.skeleton import CONTACT_KEYPOINTS, KEYPOINT_PARENTS, N_KEYPOINTS
from osdbench.plumbing import outputs

#: refine's output keys the viewer reads (``osdbench/jobs/refine.py``)
NEEDED = ("keypoints", "observation", "fps", "bone_offsets")
MAX_GIF_FRAMES = 250


class ViewError(ValueError):
    """An input the viewer cannot show; the message names the file, the field and the fix."""


@dataclass
class Scene:
    """What the viewer draws: (T, 26, 3) keypoints in metres, z up, ground at z = 0."""

    fps: float
    input: np.ndarray
    refined: np.ndarray
    input_contacts: np.ndarray    # (T, 2) left, right foot in contact
    refined_contacts: np.ndarray  # (T, 2)
    truth: np.ndarray | None = None
    title: str = ""
    #: refine's plausibility summary, {measure: (input, output)} (mm; ``OUTPUT.npz``'s plausibility_*), or None
    plausibility: dict | None = None

    @property
    def frames(self) -> int:
        return len(self.refined)

    def per_frame_mpjpe(self) -> dict[str, np.ndarray] | None:
        """Root-relative MPJPE (mm) of each frame, input and refined against the truth; None without one."""
        if self.truth is None:
            return None

        def err(p):
            rel = lambda x: x - x[:, :1]  # noqa: E731
            return 1000.0 * np.linalg.norm(rel(p) - rel(self.truth), axis=-1).mean(-1)

        return {"input": err(self.input), "refined": err(self.refined)}


def _read_npz(path: Path, what: str) -> dict:
    if not path.exists():
        raise ViewError(f"{path}: no such file; give the .npz that `osdbench refine ... -o OUT` wrote ({what})")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001 - any failure to read it means it is not a usable npz
        raise ViewError(f"{path}: not a readable .npz ({str(e).splitlines()[0][:100]}); give the .npz that "
                        f"`osdbench refine` wrote ({what})") from None


def _keypoints(path: Path, field: str, value: np.ndarray) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != 3 or a.shape[1:] != (N_KEYPOINTS, 3):
        raise ViewError(f"{path}: field '{field}' has shape {a.shape}; expected (T, {N_KEYPOINTS}, 3) keypoints "
                        "(metres, the proxy's order: osdbench/core/skeleton.py)")
    if not np.isfinite(a).all():
        raise ViewError(f"{path}: field '{field}' holds NaN or inf; refine the recording again")
    return a


#: frame rates (Hz) a refine output may carry
FPS_RANGE = (0.1, 1000.0)


def _frame_rate(path: Path, value) -> float:
    a = np.asarray(value)
    if a.shape != () or a.dtype.kind not in "iuf" or not FPS_RANGE[0] <= float(a) <= FPS_RANGE[1]:
        raise ViewError(f"{path}: field 'fps' is {a.tolist()!r}; expected one frame rate in Hz between "
                        f"{FPS_RANGE[0]:g} and {FPS_RANGE[1]:g} (refine writes it)")
    return float(a)


def load_scene(output_npz: str | Path, truth: str | Path | None = None) -> Scene:
    """The scene of one refine output (``OUTPUT.npz``: keypoints, observation, fps, bone_offsets, and
    input_keypoints where refine wrote them), optionally with a ground truth's keypoints."""
    import torch

    from osdbench.data.contacts import contact_labels
    from osdbench.simulators.kinematics import forward_kinematics

    path = Path(output_npz)
    data = _read_npz(path, "a refine output")
    missing = [k for k in NEEDED if k not in data]
    if missing:
        raise ViewError(f"{path}: missing field(s) {', '.join(missing)}; this is not an `osdbench refine` output "
                        "-- run `osdbench refine RUN_DIR INPUT -o OUT` and view OUT.npz")
    refined = _keypoints(path, "keypoints", data["keypoints"])
    if "input_keypoints" in data:
        inp = _keypoints(path, "input_keypoints", data["input_keypoints"])
    else:  # outputs written before refine saved them: the observation on the output's skeleton
        bones = np.asarray(data["bone_offsets"])
        if bones.shape != (N_KEYPOINTS, 3) or np.asarray(data["observation"]).ndim != 2:
            raise ViewError(f"{path}: field 'bone_offsets' has shape {bones.shape} (expected ({N_KEYPOINTS}, 3)): "
                            "an output of an older osdbench; refine the recording again")
        with torch.no_grad():
            inp = forward_kinematics(torch.as_tensor(data["observation"], dtype=torch.float64),
                                     torch.as_tensor(data["bone_offsets"], dtype=torch.float64)).numpy()
    if len(inp) != len(refined):
        raise ViewError(f"{path}: 'observation' has {len(inp)} frames and 'keypoints' {len(refined)}; they must match")
    gt = None
    if truth is not None:
        tpath = Path(truth)
        gt = _keypoints(tpath, "keypoints", _read_npz(tpath, "--truth: an .npz with keypoints (T, 26, 3)")
                        .get("keypoints", np.zeros((0,))))
        if len(gt) != len(refined):
            raise ViewError(f"{tpath}: 'keypoints' has {len(gt)} frames, the refined recording {len(refined)}; "
                            "give the truth on the refined recording's frames (its rate, from frame 0)")
    if len(refined) < 2:
        raise ViewError(f"{path}: field 'keypoints' has {len(refined)} frame(s); an animation needs at least 2")
    fps = _frame_rate(path, data["fps"])
    plausibility = None
    if all(k in data for k in ("plausibility_keys", "plausibility_input", "plausibility_output")):
        plausibility = {str(k): (float(a), float(b)) for k, a, b in zip(
            data["plausibility_keys"], data["plausibility_input"], data["plausibility_output"])}
    return Scene(fps=fps, input=inp, refined=refined, input_contacts=contact_labels(inp),
                 refined_contacts=contact_labels(refined), truth=gt, title=path.stem, plausibility=plausibility)


# ---------------------------------------------------------------------------------------------
# the animation
# ---------------------------------------------------------------------------------------------
BONES = [(k, p) for k, p in enumerate(KEYPOINT_PARENTS) if p >= 0]
BONE_ENDS = np.array([(p, k) for k, p in BONES])  # (25, 2): each bone's parent and child keypoint
FEET = [list(f) for f in CONTACT_KEYPOINTS]


def _limits(scene: Scene) -> tuple[np.ndarray, float, float]:
    """The horizontal centre (3,), the half-width of the square floor patch and the height shown (m)."""
    pts = np.concatenate([scene.input, scene.refined]).reshape(-1, 3)
    centre = 0.5 * (pts.min(0) + pts.max(0))
    half = 0.5 * float((pts.max(0) - pts.min(0))[:2].max()) + 0.3
    return centre, half, float(pts[:, 2].max()) + 0.1


def write_animation(scene: Scene, path: str | Path, max_frames: int = MAX_GIF_FRAMES) -> Path:
    """A GIF of the scene (every frame up to ``max_frames``, evenly subsampled beyond), written by Pillow.

    The still parts (axes, ticks, labels, ground plane, legend) are drawn once and kept as a background; each
    frame restores it and draws only the moving artists (the skeletons, the feet, the title, the time bar):
    matplotlib's blitting, one draw of ~60 artists a frame instead of the whole figure (the 3D axes' ticks and
    labels were 70 % of a frame's time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgb
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    from PIL import Image

    path = Path(path)
    step = max(1, int(np.ceil(scene.frames / max_frames)))
    frames = list(range(0, scene.frames, step))
    centre, half, top = _limits(scene)
    fig = plt.figure(figsize=(6.4, 5.6), dpi=80)
    ax = fig.add_axes([0.0, 0.1, 1.0, 0.82], projection="3d")
    bar = fig.add_axes([0.08, 0.04, 0.84, 0.025])
    gx, gy = np.meshgrid(np.linspace(centre[0] - half, centre[0] + half, 2),
                         np.linspace(centre[1] - half, centre[1] + half, 2))
    colour = {"input": "0.6", "refined": "tab:blue"}
    skeletons = {w: ax.add_collection3d(Line3DCollection(getattr(scene, w)[0][BONE_ENDS], colors=c, linewidths=2,
                                                         animated=True), autolim=False)
                 for w, c in colour.items()}  # one artist a skeleton: its 25 bones as segments
    feet = {w: ax.scatter([], [], [], s=18, animated=True) for w in colour}
    ax.plot_surface(gx, gy, np.zeros_like(gx), color="0.85", alpha=0.4)
    ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half),
           zlim=(0, top), xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.set_box_aspect((1, 1, top / (2 * half)))  # metres the same along every axis
    ax.legend([Line2D([], [], color=c, lw=2) for c in colour.values()], list(colour), loc="upper left")
    bar.set(xlim=(0, scene.frames / scene.fps), ylim=(0, 1), yticks=[], xlabel="")
    bar.tick_params(labelsize=7)
    progress = bar.add_patch(Rectangle((0, 0), 0, 1, color="tab:blue", animated=True))  # the time bar
    # a figure text where the axes' title sat (an animated axes title is placed as if empty: over the legend)
    title = fig.text(0.5, 0.946, "", ha="center", va="center", fontsize="large", animated=True)
    canvas = fig.canvas
    canvas.draw()  # the still parts, once (and the 3D axes' projection the moving artists draw with)
    background = canvas.copy_from_bbox(fig.bbox)

    def draw(i: int) -> Image.Image:
        canvas.restore_region(background)
        for which, pts in (("input", scene.input[i]), ("refined", scene.refined[i])):
            skeletons[which].set_segments(pts[BONE_ENDS])  # (25, 2, 3): parent, child
            contacts = getattr(scene, f"{which}_contacts")[i]
            feet[which]._offsets3d = tuple(pts[sum(FEET, [])].T)
            feet[which].set_color(["tab:red" if contacts[f] else colour[which] for f in range(2) for _ in FEET[f]])
            for artist in (skeletons[which], feet[which]):
                artist.do_3d_projection()  # what the axes' own draw does before drawing a 3D collection
                ax.draw_artist(artist)
        t = i / scene.fps
        progress.set_width(t)
        bar.draw_artist(progress)
        title.set_text(f"{scene.title}  t = {t:5.2f} s  (red: foot in contact)")
        fig.draw_artist(title)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    first = draw(frames[0])
    # one palette for every frame: the first frame's (median cut) with the moving artists' colours added (a
    # foot may turn red later); mapping a frame onto it is 0.4 ms, a median cut of its own 20 ms
    swatch = np.concatenate([first, np.repeat(np.array([to_rgb(c) for c in (*colour.values(), "tab:red")])[:, None]
                                              .repeat(first.shape[1], 1) * 255, 4, axis=0).astype(np.uint8)])
    palette = Image.fromarray(swatch).quantize()
    images = [Image.fromarray(first if i == frames[0] else draw(i)).quantize(palette=palette,
                                                                             dither=Image.Dither.NONE)
              for i in frames]
    plt.close(fig)
    duration_ms = 1000.0 * step / max(scene.fps, 1e-9)

    def write(tmp: Path) -> None:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=duration_ms, loop=0)

    return outputs.atomic_write(path, write)


# ---------------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------------
def _round(a: np.ndarray, digits: int = 4) -> list:
    return np.round(np.asarray(a, dtype=np.float64), digits).tolist()


def scene_json(scene: Scene) -> str:
    metrics = scene.per_frame_mpjpe()
    return json.dumps({
        "title": scene.title, "fps": scene.fps, "frames": scene.frames,
        "bones": BONES, "feet": FEET,
        "input": _round(scene.input), "refined": _round(scene.refined),
        "input_contacts": _round(scene.input_contacts, 0), "refined_contacts": _round(scene.refined_contacts, 0),
        "truth": None if scene.truth is None else _round(scene.truth),
        "mpjpe": None if metrics is None else {k: _round(v, 1) for k, v in metrics.items()},
        "plausibility": scene.plausibility,
    }, separators=(",", ":"))


def write_html(scene: Scene, path: str | Path) -> Path:
    """The self-contained page (``PAGE`` with the scene's JSON inlined)."""
    return outputs.write_text(path, PAGE.replace("/*SCENE*/null", scene_json(scene)))


def view(output_npz: str | Path, out: str | Path | None = None, truth: str | Path | None = None,
         gif: bool = True) -> dict[str, Path]:
    """Write the animation and the page of a refine output; returns their paths."""
    scene = load_scene(output_npz, truth)
    base = outputs.output_stem(out if out is not None else output_npz, (".npz", ".gif", ".html"),
                               Path(output_npz).stem)
    written = {"html": write_html(scene, outputs.with_extension(base, ".html"))}
    if gif:
        written["gif"] = write_animation(scene, outputs.with_extension(base, ".gif"))
    return written


def main(output_npz: str, out: str | None, truth: str | None, gif: bool = True) -> int:
    written = view(output_npz, out, truth, gif)
    print("wrote " + ", ".join(str(p) for p in written.values()))
    return 0


PAGE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>osdbench view</title>
<style>
  body { font: 14px system-ui, sans-serif; margin: 12px; color: #222; }
  #stage { border: 1px solid #ccc; cursor: grab; display: block; }
  #controls { display: flex; gap: 10px; align-items: center; margin-top: 8px; width: 720px; }
  #scrub { flex: 1; }
  .legend span { display: inline-block; width: 14px; height: 4px; margin: 0 4px 2px 10px; }
</style>
</head>
<body>
<div><b id="title"></b>
  <span class="legend"><span style="background:#999"></span>input<span style="background:#1f77b4"></span>refined
  <span style="background:#d62728"></span>foot in contact<span style="background:#2ca02c"></span>truth</span></div>
<canvas id="stage" width="720" height="540"></canvas>
<div id="controls">
  <button id="play" type="button">play</button>
  <input id="scrub" type="range" min="0" value="0" step="1">
  <span id="time"></span>
</div>
<div id="metrics"></div>
<table id="plausibility"></table>
<script>
"use strict";
(function () {
  const scene = /*SCENE*/null;
  const canvas = document.getElementById("stage");
  const ctx = canvas.getContext("2d");
  const scrub = document.getElementById("scrub");
  const playButton = document.getElementById("play");
  scrub.max = String(scene.frames - 1);
  document.getElementById("title").textContent = scene.title;
  if (scene.plausibility) {  // refine's summary, input -> output (osdbench/core/plausibility.py)
    const table = document.getElementById("plausibility");
    const row = cells => { const tr = table.insertRow(); cells.forEach(c => { tr.insertCell().textContent = c; }); };
    row(["plausibility (mm)", "input", "refined"]);
    for (const [name, v] of Object.entries(scene.plausibility)) row([name, v[0].toFixed(1), v[1].toFixed(1)]);
  }

  // the camera: turntable around the scene's centre (drag to turn), perspective projection
  const all = scene.input.concat(scene.refined).flat();
  const lo = [0, 1, 2].map(a => Math.min(...all.map(p => p[a])));
  const hi = [0, 1, 2].map(a => Math.max(...all.map(p => p[a])));
  const centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])];
  const radius = 0.5 * Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) + 0.5;
  const cam = { yaw: -0.6, pitch: 0.35, distance: 3.2 * radius };

  function project(p) {
    const x = p[0] - centre[0], y = p[1] - centre[1], z = p[2] - centre[2];
    const cy = Math.cos(cam.yaw), sy = Math.sin(cam.yaw), cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
    const xr = cy * x - sy * y, yr = sy * x + cy * y;       // turn about z (up)
    const depth = cp * yr + sp * z, up = -sp * yr + cp * z;  // tilt toward the viewer
    const f = 1.6 * canvas.height / (cam.distance + depth);
    return [canvas.width / 2 + f * xr, canvas.height / 2 - f * up];
  }

  function line(a, b, colour, width) {
    ctx.strokeStyle = colour; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
  }

  function drawGround() {
    const n = 8, g0 = [centre[0] - radius, centre[1] - radius], step = 2 * radius / n;
    for (let i = 0; i <= n; i++) {
      line(project([g0[0] + i * step, g0[1], 0]), project([g0[0] + i * step, g0[1] + 2 * radius, 0]), "#ddd", 1);
      line(project([g0[0], g0[1] + i * step, 0]), project([g0[0] + 2 * radius, g0[1] + i * step, 0]), "#ddd", 1);
    }
  }

  function drawSkeleton(points, colour, contacts) {
    const pts = points.map(project);
    for (const [k, p] of scene.bones) line(pts[p], pts[k], colour, 3);
    if (contacts) {
      scene.feet.forEach((foot, side) => {
        ctx.fillStyle = contacts[side] ? "#d62728" : colour;
        for (const k of foot) { ctx.beginPath(); ctx.arc(pts[k][0], pts[k][1], 4, 0, 2 * Math.PI); ctx.fill(); }
      });
    }
    return pts;
  }

  const state = {
    frame: 0, playing: false, drawn: {},
    setFrame(i) {
      this.frame = Math.max(0, Math.min(scene.frames - 1, Math.round(i)));
      scrub.value = String(this.frame);
      render();
    },
    projected(which) { return this.drawn[which]; },
  };
  window.osdbenchView = state;

  function render() {
    const i = state.frame;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    drawGround();
    if (scene.truth) state.drawn.truth = drawSkeleton(scene.truth[i], "#2ca02c", null);
    state.drawn.input = drawSkeleton(scene.input[i], "#999", scene.input_contacts[i]);
    state.drawn.refined = drawSkeleton(scene.refined[i], "#1f77b4", scene.refined_contacts[i]);
    const t = i / scene.fps;
    document.getElementById("time").textContent = `frame ${i} / ${scene.frames - 1}, ${t.toFixed(2)} s`;
    document.getElementById("metrics").textContent = scene.mpjpe
      ? `MPJPE this frame: input ${scene.mpjpe.input[i].toFixed(1)} mm, refined ${scene.mpjpe.refined[i].toFixed(1)} mm`
      : "no ground truth given (osdbench view OUT.npz --truth TRUTH.npz adds per-frame MPJPE)";
  }

  let last = null;
  function tick(now) {
    if (!state.playing) { last = null; return; }
    if (last === null) last = now;
    const advance = Math.floor((now - last) * scene.fps / 1000);
    if (advance > 0) { last = now; state.setFrame((state.frame + advance) % scene.frames); }
    requestAnimationFrame(tick);
  }
  playButton.addEventListener("click", () => {
    state.playing = !state.playing;
    playButton.textContent = state.playing ? "pause" : "play";
    if (state.playing) requestAnimationFrame(tick);
  });
  scrub.addEventListener("input", () => state.setFrame(Number(scrub.value)));

  let drag = null;
  canvas.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", () => { drag = null; });
  window.addEventListener("mousemove", e => {
    if (!drag) return;
    cam.yaw += 0.01 * (e.clientX - drag[0]);
    cam.pitch = Math.max(-1.4, Math.min(1.4, cam.pitch + 0.01 * (e.clientY - drag[1])));
    drag = [e.clientX, e.clientY];
    render();
  });
  render();
  state.ready = true;
})();
</script>
</body>
</html>
"""
