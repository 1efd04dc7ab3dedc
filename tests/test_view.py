"""``osdbench view``: the scene read from a refine output, the animation, the self-contained page, and the page
in a real browser (Debian's chromium + chromedriver through selenium; installed by ``ensure_browser`` where
missing and the machine allows it)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
import torch

from osdbench.core import state
from osdbench.jobs import view
from osdbench.simulators.kinematics import ForwardKinematics


def _walk(frames: int = 30) -> np.ndarray:
    """(T, 67) a body stepping forward, its left hip swinging (z up, feet near the ground)."""
    q = state.identity_q(frames, dtype=torch.float64)
    t = torch.arange(frames, dtype=torch.float64) / 25.0
    q[:, 1] = 0.8 * t                               # forward (y)
    q[:, 2] = 0.93
    q[:, state.JOINT_ANGLES.start + 1] = 0.5 * torch.sin(4 * t)  # left hip, about x
    return q.numpy()


def write_refine_output(path, frames: int = 30, with_input_keypoints: bool = True):
    """A refine output (the fields ``osdbench/jobs/refine.py`` writes): refined = the walk, input = the walk
    with noise, on the average bones."""
    fk = ForwardKinematics()
    q = _walk(frames)
    obs = q.copy()
    obs[:, state.JOINT_ANGLES] += np.random.default_rng(0).normal(0, 0.05, (frames, 60))
    kp = fk(torch.from_numpy(q).float()).double().numpy()
    kp_obs = fk(torch.from_numpy(obs).float()).double().numpy()
    fields = {"q": q, "keypoints": kp, "observation": obs, "fps": 25.0,
              "bone_offsets": fk.offsets.detach().double().numpy()}
    if with_input_keypoints:
        fields["input_keypoints"] = kp_obs
    np.savez(path, **fields)
    return kp, kp_obs


def test_scene_reads_a_refine_output_and_scores_against_a_truth(tmp_path):
    kp, kp_obs = write_refine_output(tmp_path / "out.npz")
    np.savez(tmp_path / "truth.npz", keypoints=kp)
    scene = view.load_scene(tmp_path / "out.npz", tmp_path / "truth.npz")
    assert scene.frames == 30 and scene.fps == 25.0
    np.testing.assert_allclose(scene.input, kp_obs)
    m = scene.per_frame_mpjpe()
    assert m["refined"].max() < 1e-3 and m["input"].mean() > 5.0  # mm: the truth is the refined walk
    assert scene.refined_contacts.shape == (30, 2)
    # an output written before refine saved the input's keypoints: the observation on its skeleton
    write_refine_output(tmp_path / "old.npz", with_input_keypoints=False)
    np.testing.assert_allclose(view.load_scene(tmp_path / "old.npz").input, kp_obs, atol=1e-5)


@pytest.mark.parametrize("case, match", [
    ("missing", r"missing field\(s\) keypoints.*osdbench refine"),
    ("shape", r"field 'keypoints' has shape \(30, 17, 3\); expected \(T, 26, 3\)"),
    ("nan", r"field 'keypoints' holds NaN"),
    ("truth_frames", r"truth.npz: 'keypoints' has 10 frames, the refined recording 30"),
    ("absent", r"absent.npz: no such file"),
])
def test_bad_inputs_get_one_line_naming_file_and_field(tmp_path, case, match):
    path, truth = tmp_path / "out.npz", None
    kp, kp_obs = write_refine_output(path)
    data = dict(np.load(path))
    if case == "missing":
        del data["keypoints"]
    elif case == "shape":
        data["keypoints"] = data["keypoints"][:, :17]
    elif case == "nan":
        data["keypoints"][3, 2, 1] = np.nan
    elif case == "truth_frames":
        truth = tmp_path / "truth.npz"
        np.savez(truth, keypoints=kp[:10])
    elif case == "absent":
        path = tmp_path / "absent.npz"
    if case != "absent":
        np.savez(tmp_path / "out.npz", **data)
    with pytest.raises(view.ViewError, match=match) as e:
        view.load_scene(path, truth)
    assert "\n" not in str(e.value)


def test_animation_frames_move_and_leave_no_trail(tmp_path):
    """Each GIF frame is drawn on the restored background (blitting): the refined skeleton's blue pixels
    move with the walk and do not pile up frame after frame; the frame delay is the recording's rate."""
    from PIL import Image

    kp, _ = write_refine_output(tmp_path / "out.npz", frames=30)
    gif = Image.open(view.view(tmp_path / "out.npz")["gif"])
    blue = []
    for i in (0, 15, 29):
        gif.seek(i)
        rgb = np.asarray(gif.convert("RGB")).astype(int)
        rgb = rgb[: int(0.85 * len(rgb))]  # above the time bar (blue too, and growing by design)
        blue.append((rgb[..., 2] - rgb[..., 0] > 80) & (rgb[..., 2] > 120))  # tab:blue, not the grey or white
    counts = [int(b.sum()) for b in blue]
    assert min(counts) > 50 and max(counts) < 2.0 * min(counts), counts  # a trail would grow the count
    centroids = [np.argwhere(b).mean(0) for b in blue]
    assert np.linalg.norm(centroids[2] - centroids[0]) > 3.0  # the walk moves across the picture
    assert gif.info["duration"] == pytest.approx(1000 / 25, abs=1)


def test_animation_and_page_are_written(tmp_path):
    from PIL import Image

    write_refine_output(tmp_path / "out.npz", frames=12)
    written = view.view(tmp_path / "out.npz")
    gif = Image.open(written["gif"])
    assert gif.n_frames == 12 and gif.size[0] > 300
    html = written["html"].read_text()
    assert "<script" in html and "http://" not in html and "https://" not in html  # nothing from the network
    scene = json.loads(re.search(r"const scene = (\{.*?\});\n", html).group(1))
    assert scene["frames"] == 12 and len(scene["refined"][0]) == 26
    assert scene["plausibility"] is None  # an output without refine's summary
    # refine's plausibility summary (its three fields) reaches the page, input and output side by side
    with np.load(tmp_path / "out.npz") as z:
        fields = dict(z)
    np.savez(tmp_path / "p.npz", **fields, plausibility_keys=np.array(["stance_slide_mm", "jitter_mm"]),
             plausibility_input=np.array([51.4, 79.7]), plausibility_output=np.array([3.0, 12.3]))
    page = view.view(tmp_path / "p.npz", gif=False)["html"].read_text()
    scene = json.loads(re.search(r"const scene = (\{.*?\});\n", page).group(1))
    assert scene["plausibility"] == {"stance_slide_mm": [51.4, 3.0], "jitter_mm": [79.7, 12.3]}


# ---------------------------------------------------------------------------------------------
# the page in a real browser
# ---------------------------------------------------------------------------------------------
def ensure_browser() -> tuple[str, str] | None:
    """(chromium, chromedriver) paths, installing Debian's packages when they are missing and apt-get can run
    (root); None when neither is possible."""
    def found():
        b = shutil.which("chromium") or shutil.which("chromium-browser")
        d = shutil.which("chromedriver")
        return (b, d) if b and d else None

    if found() or shutil.which("apt-get") is None:
        return found()
    for cmd in (["apt-get", "update", "-qq"], ["apt-get", "install", "-y", "-qq", "chromium", "chromium-driver"]):
        if subprocess.run(cmd, capture_output=True).returncode != 0:
            return None
    return found()


@pytest.fixture(scope="module")
def browser():
    pytest.importorskip("selenium", reason="the browser test needs selenium (pip install -e '.[dev]')")
    paths = ensure_browser()
    if paths is None:
        pytest.skip("no chromium + chromedriver, and apt-get could not install them")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = paths[0]
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=900,800"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(paths[1]), options=opts)
    yield driver
    driver.quit()


def test_page_in_a_real_browser_scrubs_plays_and_renders(tmp_path, browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    kp, _ = write_refine_output(tmp_path / "out.npz", frames=30)
    np.savez(tmp_path / "truth.npz", keypoints=kp)
    page = view.view(tmp_path / "out.npz", truth=tmp_path / "truth.npz", gif=False)["html"]
    browser.get(page.resolve().as_uri())
    WebDriverWait(browser, 10).until(lambda d: d.execute_script("return !!(window.osdbenchView || {}).ready"))
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
    before = browser.execute_script("return window.osdbenchView.projected('refined')")
    assert len(before) == 26
    # the scrub bar, driven as a user does (keys on the focused slider), moves the skeleton
    scrub = browser.find_element(By.ID, "scrub")
    scrub.click()
    scrub.send_keys("\ue014" * 5)  # arrow right
    frame = browser.execute_script("return window.osdbenchView.frame")
    after = browser.execute_script("return window.osdbenchView.projected('refined')")
    assert frame == int(scrub.get_attribute("value"))
    assert frame > 0 and np.abs(np.array(after) - np.array(before)).max() > 1.0  # pixels
    assert "refined 0.0 mm" in browser.find_element(By.ID, "metrics").text
    # play advances the frame by itself
    browser.find_element(By.ID, "play").click()
    WebDriverWait(browser, 5).until(lambda d: d.execute_script("return window.osdbenchView.frame") != frame)
    browser.find_element(By.ID, "play").click()
    png = browser.get_screenshot_as_png()
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(png)).convert("RGB"))
    assert img.shape[0] > 100 and img.std() > 5  # not a blank page
    (tmp_path / "screenshot.png").write_bytes(png)
