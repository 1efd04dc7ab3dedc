"""Our loop beside the authors' own, on the same inputs: the differential parity check of issue 53.

    python tools/authors_parity.py --authors-snapshot DIR --pytorch3d DIR [--out reports/authors_parity.md]

``--authors-snapshot``: a snapshot of GitHub ``cuongle1206/OSDCap`` (``main.py``, ``common/``); its modules are
imported from that folder at run time and its per-frame loop (``Processor_OSDNet``'s batch loop in ``main.py``)
is executed as written: nothing of it is copied here. Their three RBDL calls are answered by Pinocchio in RBDL's
conventions (``osdbench/simulators/floating_base.py``) on their ``common/smpl_human.urdf``; ``--pytorch3d``: a
source snapshot of ``facebookresearch/pytorch3d`` whose pure-Python ``pytorch3d/transforms`` their code imports.

What it compares (two CMU walks of the test split, 21 frames, dt = 1/30, CPU, float32):

(a) **the loops' arithmetic**: their loop with their (untrained, seeded) OSDNet records, per frame, the network's
    outputs and the priors M, h, COM; ours runs on the same observations from their start (q_0, qd_0), with those
    outputs and priors substituted (``Replay``), fused (KalmanNet + PD + inertia bias) and PD-only. The figure is
    the largest root-relative keypoint difference (mm) over the frames, both read by their forward kinematics.
    Rows: as shipped, and with each remaining difference turned off, so each one's size is on record.
(b) **the priors at the same physical poses**: our proxy character against their URDF (total mass, centre of
    mass, M and gravity after the change of coordinates between the two body frames).
(d) **PD-only tracking, untrained**: their loop and ours, each with its own untrained network, the truth as the
    observation, keypoint error at frames 1 / 5 / 10 / 20.

The report lists the commit of both and every difference with its size.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import os
import subprocess
import sys
import types
from argparse import Namespace
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from osdbench.core.authors_frame import to_authors, velocity_map

REPO = Path(__file__).resolve().parents[1]
FRAMES = 21


# ---- their code, imported from the snapshot ----------------------------------------------------------------
def rbdl_module(body_cls):
    """A module named ``rbdl`` with the four names their ``common/utils.py`` uses, answered by Pinocchio."""
    mod = types.ModuleType("rbdl")

    def loadModel(path, floating_base=True):  # noqa: N802 (RBDL's name)
        if not floating_base:
            raise ValueError("only RBDL's floating base is answered here")
        return body_cls(path)

    def CompositeRigidBodyAlgorithm(model, q, out):  # noqa: N802
        out[...] = model.mass_matrix(q)

    def NonlinearEffects(model, q, qd, out):  # noqa: N802
        out[...] = model.nonlinear_effects(q, qd)

    def CalcCenterOfMass(model, q, qd, out):  # noqa: N802
        com, mass = model.center_of_mass(q)
        out[...] = com
        return mass

    mod.loadModel, mod.CompositeRigidBodyAlgorithm = loadModel, CompositeRigidBodyAlgorithm
    mod.NonlinearEffects, mod.CalcCenterOfMass = NonlinearEffects, CalcCenterOfMass
    return mod


def import_authors(snapshot: Path, pytorch3d_src: Path) -> Namespace:
    """Their ``common.utils``, ``common.networks``, ``common.metrics``, ``common.losses`` from the snapshot."""
    from osdbench.simulators.floating_base import FloatingBaseBody

    for need in ("main.py", "common/utils.py", "common/networks.py", "common/smpl_human.urdf"):
        if not (snapshot / need).is_file():
            raise SystemExit(f"{snapshot}: no {need}; give --authors-snapshot a snapshot of cuongle1206/OSDCap")
    if not (pytorch3d_src / "pytorch3d" / "transforms" / "rotation_conversions.py").is_file():
        raise SystemExit(f"{pytorch3d_src}: no pytorch3d/transforms; give --pytorch3d a pytorch3d source snapshot")
    sys.modules["rbdl"] = rbdl_module(FloatingBaseBody)
    package = types.ModuleType("pytorch3d")  # its transforms only (pure Python): not its compiled __init__
    package.__path__ = [str(pytorch3d_src / "pytorch3d")]
    sys.modules["pytorch3d"] = package
    argv, cwd, name = sys.argv, os.getcwd(), torch.cuda.get_device_name
    sys.argv = ["main.py"]  # their utils parse the command line at import
    torch.cuda.get_device_name = lambda device=None: "cpu"  # and print the GPU's name
    sys.path.insert(0, str(snapshot))
    try:
        os.chdir(snapshot)  # their utils load common/smpl_human.urdf relative to the working directory
        import common.losses as losses
        import common.metrics as metrics
        import common.networks as networks
        import common.utils as utils
    finally:
        os.chdir(cwd)
        sys.argv, torch.cuda.get_device_name = argv, name
    return Namespace(utils=utils, networks=networks, metrics=metrics, losses=losses,
                     main=(snapshot / "main.py").read_text())


def batch_loop(main_source: str) -> tuple[ast.Module, ast.Module]:
    """Their ``for batch_id, batch in loop:`` body up to the frame loop (the start), and the frame loop itself."""
    tree = ast.parse(main_source)
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "Processor_OSDNet")
    outer = next(n for n in ast.walk(fn) if isinstance(n, ast.For) and isinstance(n.target, ast.Tuple)
                 and [e.id for e in n.target.elts] == ["batch_id", "batch"])
    k = next(i for i, s in enumerate(outer.body) if isinstance(s, ast.For) and getattr(s.target, "id", "") == "f")
    return ast.Module(outer.body[:k], []), ast.Module([outer.body[k]], [])


class Recorder:
    """Their OSDNet as their loop sees it, recording each call's outputs (or, given ``outputs``, replaying them)."""

    def __init__(self, net):
        self.net, self.calls = net, []

    def __getattr__(self, name):
        return getattr(self.net, name)

    def __call__(self, *args):
        out = self.net(*args)
        self.calls.append(out)
        return out


def run_authors(authors: Namespace, obs: torch.Tensor, truth_q: torch.Tensor, contacts: torch.Tensor,
                use_osd: bool, seed: int = 0) -> dict:
    """Their batch loop on observations ``obs`` (B, T, 67) (their convention): per frame q, the network's
    outputs and the priors; the start (q_0, qd_0); their OSDNet's learned constants."""
    u = authors.utils
    torch.manual_seed(seed)
    net = authors.networks.OSDNet(in_dim=349, gru_dim=128, hid_dim=512, nlayers=1, out_dim=128, pd_temp=0.5,
                                  c_temp=0.1, use_osd=use_osd).eval()
    rec = Recorder(net)
    priors = []

    def get_dynamics(bsize, q, qd):
        out = u.get_dynamics(bsize, q, qd)
        priors.append(out)
        return out

    b, t = obs.shape[:2]
    keypoints = torch.zeros(b, t, 32, 3)  # their test-mode metrics read 32 Human3.6M joints at h36m_jids
    fk = u.forward_kinematics(b * t, truth_q.reshape(b * t, -1).float(), u.bone_length_h36m).reshape(b, t, 26, 3)
    keypoints[:, :, u.h36m_jids] = fk
    ns = {**vars(authors.losses), **vars(authors.metrics), **vars(u), "torch": torch,
          "args": Namespace(dataset="h36m", use_osd=use_osd), "mode": "test", "osdnet": rec,
          "batch": (obs.float(), truth_q.float(), keypoints, contacts.float()), "get_dynamics": get_dynamics}
    start, frames = batch_loop(authors.main)
    with torch.no_grad():
        exec(compile(start, "main.py", "exec"), ns)  # noqa: S102 (their code, from the user's snapshot)
        q0, qd0 = ns["q"].clone(), ns["qd"].clone()
        exec(compile(frames, "main.py", "exec"), ns)  # noqa: S102
    return {"q": torch.stack(ns["result_q"], 1), "keypoints": torch.stack(ns["result_p"], 1), "q0": q0, "qd0": qd0,
            "net": rec.calls, "priors": priors, "osdnet": net, "mass": float(priors[0][0])}


# ---- ours, with their outputs substituted ------------------------------------------------------------------
def our_system(overrides: list[str]):
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    cfg = compose(["dataset=cmu", "dataset.fps=30", *overrides])  # their loop's dt = 1/30
    return OSDSystem.from_config(cfg).eval()


def substitute(system, run: dict) -> None:
    """Our system reads their network's outputs and priors of each frame (``run`` from :func:`run_authors`)."""
    net, priors, osd = run["net"], run["priors"], run["osdnet"]
    frame = {"t": 0}
    fused = system.filter.fuses
    dyn = system.dynamics

    def outputs(*_):
        out = net[frame["t"]]
        kalman, rest = (out[0], out[2:]) if fused else (None, out)
        gains, m_bias, c, fext, jacs = rest
        kp, kd = (torch.diagonal(g, dim1=-2, dim2=-1) for g in gains)
        frame["gains"], frame["kalman"] = (kp, kd), kalman
        return {"embedding": torch.zeros(c.shape[0], 1), "raw_gains": None, "m_bias": m_bias,
                "contact_logit": torch.logit(c.double()).float(), "force": fext, "jacobian": jacs}

    eps = dyn.priors.eps

    def step(_host):
        _, m, h, com = priors[frame["t"]]
        return m, h, com, torch.linalg.inv(m + eps * torch.eye(m.shape[-1]))

    system.net.forward = outputs
    system.contact_temperature = 1.0  # their contacts arrive as probabilities: the logit of them, untempered
    dyn.gains.forward = lambda raw: frame["gains"]
    dyn.priors.step = step
    if fused:
        system.filter.gain = lambda *a, **k: (frame["kalman"], None)
    with torch.no_grad():
        if system.comp_alpha is not None:
            system.comp_alpha.fill_(float(osd.comp_filter))
        if fused:
            system.H.copy_(osd.obs_model)
            system.C.copy_(osd.adp_model)
        dyn.contacts.grf_compensation.fill_(float(osd.grf_comp))
    return frame


def run_ours(system, obs: torch.Tensor, run: dict) -> torch.Tensor:
    """Our loop from their start on ``obs`` (B, T, 67, our convention: the loop turns it into theirs) with their
    outputs substituted: q (B, T - 1, 67) in their convention."""
    frame = substitute(system, run)
    with torch.no_grad():
        ls = system.init_loop(obs[:, 0].float())
        ls = replace(ls, q=run["q0"].float(), qd=run["qd0"].float(), q_prev=run["q0"].float(),
                     q_prior=run["q0"].float())
        out = []
        for t in range(obs.shape[1] - 1):
            frame["t"] = t
            ls, o = system.step(ls, obs[:, t + 1].float())
            out.append(o["q"])
    return to_authors(torch.stack(out, 1))


def map_parameters(system, osd) -> int:
    """Their OSDNet's parameters onto our system (``model.heads: authors``, ``filter.architecture: authors``):
    returns how many values were copied. Their GRU reads [state, M, differences], ours [state, differences, M]."""
    from osdbench.method.authors_net import AUTHORS_PARAMETERS

    theirs = dict(osd.named_parameters())
    copied = 0
    with torch.no_grad():
        for ours, name in AUTHORS_PARAMETERS.items():
            target = system.net.get_parameter(ours) if hasattr(system.net, "get_parameter") else None
            if target is None or name not in theirs:
                continue
            target.copy_(theirs[name])
            copied += target.numel()
        dyn = system.dynamics
        dyn.gains.log_kp_ceiling.copy_(osd.lim_p.log())
        dyn.gains.log_kd_ceiling.copy_(osd.lim_d.log())
        dyn.contacts.grf_compensation.fill_(float(osd.grf_comp))
        system.comp_alpha.fill_(float(osd.comp_filter))
        copied += 66 * 2 + 2
        if system.filter.fuses:
            f = system.filter
            w = theirs["gru.weight_ih_l0"]
            n_state, n_m = 349, 66 * 66
            f.gru.weight_ih.copy_(torch.cat([w[:, :n_state], w[:, n_state + n_m:], w[:, n_state:n_state + n_m]], 1))
            for ours, name in (("weight_hh", "weight_hh_l0"), ("bias_ih", "bias_ih_l0"), ("bias_hh", "bias_hh_l0")):
                getattr(f.gru, ours).copy_(theirs[f"gru.{name}"])
            for ours, name in (("gru_norm", "norm_gru"), ("gru_branch", "gru_2out_k"), ("trunk_branch", "hid_2out_k"),
                               ("out", "out_2k")):
                getattr(f, ours).weight.copy_(theirs[f"{name}.weight"])
                getattr(f, ours).bias.copy_(theirs[f"{name}.bias"])
            system.H.copy_(osd.obs_model)
            system.C.copy_(osd.adp_model)
            copied += sum(p.numel() for p in f.parameters()) + 2 * 67 * 67
    return copied


def run_ours_whole(authors: Namespace, system, obs: torch.Tensor, run: dict, contacts0: torch.Tensor) -> torch.Tensor:
    """(c): our loop as it is (their parameters mapped in, our forward kinematics and our priors on their URDF)
    from their start and first contacts, on ``obs`` (B, T, 67, ours): q (B, T - 1, 67) in their convention."""
    with torch.no_grad():
        ls = system.init_loop(obs[:, 0].float())
        q0 = run["q0"].float()
        ls = replace(ls, q=q0, qd=run["qd0"].float(), q_prev=q0, q_prior=q0, contacts=contacts0.float(),
                     feet=system._feet(q0, None), prev_keypoints=system._loop_fk(q0, None))
        out = []
        for t in range(obs.shape[1] - 1):
            ls, o = system.step(ls, obs[:, t + 1].float())
            out.append(o["q"])
    return to_authors(torch.stack(out, 1))


def with_their_com_bug(system) -> None:
    """Our priors' centre of mass replaced by batch element 0's for every sequence, as their ``get_dynamics``
    computes it (``CalcCenterOfMass(humanoid, q_np[0, :], ...)``): to show that this is what remains."""
    step = system.dynamics.priors.step

    def first_com(host):
        m, h, com, m_inv = step(host)
        return m, h, com[:1].expand_as(com).clone(), m_inv
    system.dynamics.priors.step = first_com


def compare_whole_loops(authors: Namespace, data: dict, urdf: Path) -> list[dict]:
    """(c): per row and sequence, the largest root-relative keypoint difference (mm) over the first 1 / 5 / 10 /
    20 frames; as shipped, and with their centre-of-mass bug reproduced."""
    obs, truth = to_authors(data["observation"]), to_authors(data["q"])
    rows = []
    for row, base in ROWS.items():
        run = run_authors(authors, obs, truth, data["contacts"], use_osd=row == "fused")
        for variant in ("as shipped, their URDF given", "with their COM input (batch element 0's for all)"):
            system = our_system(base + [f"character.urdf={urdf}"])
            copied = map_parameters(system, run["osdnet"])
            if "COM" in variant:
                with_their_com_bug(system)
            ours = run_ours_whole(authors, system, data["observation"], run, data["contacts"][:, 0])
            n_theirs = sum(p.numel() for p in run["osdnet"].parameters())
            for b, name in enumerate(data["names"]):
                rows.append({"row": row, "variant": variant, "clip": name, "copied": copied, "theirs": n_theirs,
                             "mm": [root_relative_mm(authors, run["q"][b:b + 1, :k], ours[b:b + 1, :k])
                                    for k in (1, 5, 10, 20)]})
    return rows


def root_relative_mm(authors: Namespace, qa: torch.Tensor, qb: torch.Tensor) -> float:
    """The largest root-relative keypoint difference (mm) of two (B, T, 67) trajectories, by their FK."""
    u = authors.utils
    b, t = qa.shape[:2]

    def kp(q):
        p = u.forward_kinematics(b * t, q.reshape(b * t, -1).float(), u.bone_length_h36m).reshape(b, t, 26, 3)
        return p - p[:, :, :1]

    return float((kp(qa) - kp(qb)).norm(dim=-1).max() * 1000.0)


# ---- inputs -----------------------------------------------------------------------------------------------
def walks(n: int = 2) -> dict:
    """``n`` walk windows of the CMU test split (our convention): observation, truth q, contacts (B, 21, ...)."""
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.config import compose

    dm = MotionDataModule(compose(["dataset=cmu"]))
    dm.setup()
    ds = dm.test_set
    picks, seen = [], set()
    for i, (name, kind) in enumerate(zip(ds.names, ds.kinds)):
        clip = name.split("@")[0]
        if kind == "walk" and clip not in seen:
            picks.append(i)
            seen.add(clip)
        if len(picks) == n:
            break
    if len(picks) < n:
        raise SystemExit(f"the CMU test split has {len(picks)} walk clips, {n} needed")
    pick = torch.tensor(picks)
    return {"names": [ds.names[i] for i in picks], **{k: ds.tensors[k][pick, :FRAMES].double()
                                                        for k in ("observation", "q", "contacts")}}


# ---- the comparisons --------------------------------------------------------------------------------------
#: the fused row and the PD-only row of the authors' method, in our config
ROWS = {"fused": ["filter=kalmannet", "dynamics=pd_inertia_bias", "profile=paper"],
        "PD-only": ["filter=none", "dynamics=pd_inertia_bias", "profile=paper"]}
#: each remaining departure, turned back to ours: what it moves is its size
DEPARTURES = {
    "as shipped, their URDF given": [],
    "root PD error: full rotation vector (ours before)": ["dynamics.integration.pd_error=rotation_vector"],
    "M^-1 of M + 1e-4 I (ours before)": ["dynamics.priors.mass_regularization=1.0e-4"],
}


def compare_loops(authors: Namespace, data: dict, urdf: Path) -> list[dict]:
    """(a): per row and variant, the largest root-relative keypoint difference (mm) over the first 1 / 5 / 10 / 20
    frames. Ours runs as shipped with their URDF given (``character.urdf``), and with each departure put back."""
    obs = to_authors(data["observation"])
    truth = to_authors(data["q"])
    rows = []
    for row, base in ROWS.items():
        run = run_authors(authors, obs, truth, data["contacts"], use_osd=row == "fused")
        for label, extra in {**DEPARTURES, "no URDF given: our proxy's total mass, 69.89 kg": None}.items():
            overrides = base + (extra if extra is not None else []) + ([f"character.urdf={urdf}"] if extra is not None
                                                                       else [])
            ours = run_ours(our_system(overrides), data["observation"], run)
            diff = [root_relative_mm(authors, run["q"][:, :k], ours[:, :k]) for k in (1, 5, 10, 20)]
            rows.append({"row": row, "variant": label, "mm": diff})
    return rows


def without_intermediate_inertia(urdf: Path) -> Path:
    """A temporary copy of their URDF (never kept) whose z and x revolute links carry no rotational inertia: each
    of those links turns with its chain's first (or second) Euler rate, about an axis that differs between their
    Euler axes and ours, so its 0.1 kg m^2 makes M depend on the choice of coordinates."""
    import re
    import tempfile

    def strip(link):
        return re.sub(r'(i(?:xx|yy|zz)\s*=\s*)"[^"]*"', r'\1"0"', link.group(0))

    text = re.sub(r'<link\s+name\s*=\s*"[^"]*_r[zx]"\s*>.*?</link>', strip, urdf.read_text(), flags=re.S)
    out = Path(tempfile.mkdtemp()) / "without_intermediate_inertia.urdf"
    out.write_text(text)
    return out


def compare_priors(authors: Namespace, data: dict, urdf: Path) -> list[dict]:
    """Our character (the proxy, and the one read from their URDF) against their URDF through the RBDL stand-in,
    at the same physical poses (the walks' truth at frames 0, 5, 10, 15): M, gravity h(q, 0), h(q, qd) at a velocity
    (0.1 x the truth's), the centre of mass. Ours are taken into their coordinates: qd_ours = J qd_theirs, so
    M -> J^T M J and h -> J^T (h + M dJ/dt qd_theirs) (dJ/dt by a central difference along the motion)."""
    from osdbench.simulators.character import Character
    from osdbench.simulators.rigid_body import PriorsPool, keypoint_positions

    u, body = authors.utils, authors.utils.humanoid
    q_ours = data["q"][:, 0:16:5].reshape(-1, 67)
    q_theirs = to_authors(q_ours)
    later = to_authors(data["q"][:, 1:17:5].reshape(-1, 67))
    from osdbench.core import state

    rates = (state.joint_angles(later) - state.joint_angles(q_theirs)).reshape(-1, 60)
    # a motion's size of velocity (its root part a plain difference: any value will do)
    qd_theirs = 0.1 * 30.0 * torch.cat([later[:, :6] - q_theirs[:, :6], rates], -1)
    jac = velocity_map(q_theirs).numpy()
    eps = 1e-5
    jdot = (velocity_map(state.integrate(q_theirs, eps * qd_theirs, 1.0, "linear")).numpy()
            - velocity_map(state.integrate(q_theirs, -eps * qd_theirs, 1.0, "linear")).numpy()) / (2 * eps)
    qt, vt = q_theirs.numpy(), qd_theirs.numpy()
    g_t = np.stack([body.nonlinear_effects(q, np.zeros(66)) for q in qt])
    com_t = np.stack([body.center_of_mass(q)[0] for q in qt])
    rel = lambda a, b: float(np.linalg.norm(a - b) / np.linalg.norm(b))  # noqa: E731
    fk_theirs = u.forward_kinematics(qt.shape[0], q_theirs.float(), u.bone_length_h36m).double()
    stripped = without_intermediate_inertia(urdf)
    rows = []
    identity = np.broadcast_to(np.eye(66), jac.shape)
    for label, char in (("our proxy in our frame (character.urdf=null, character.frame=ours)", Character()),
                        ("our proxy in their frame (character.urdf=null; the default)", Character(frame="authors")),
                        ("their URDF in our frame (character.frame=ours)", Character(urdf=urdf)),
                        ("their URDF in their frame (character.urdf=PATH; the default frame)",
                         Character(urdf=urdf, frame="authors")),
                        ("their URDF in our frame, both without the z and x links' rotational inertia (a check)",
                         Character(urdf=stripped))):
        theirs = type(body)(stripped) if "check" in label else body  # the check strips both sides
        m_t = np.stack([theirs.mass_matrix(q) for q in qt])
        h_t = np.stack([theirs.nonlinear_effects(q, v) for q, v in zip(qt, vt)])
        pool = PriorsPool(char, root_angular_velocity="body")
        # a model in their frame reads their numbers as they are (J = I); one in ours reads ours, mapped by J
        own, j, j_dot = (q_theirs, identity, 0 * jdot) if char.frame == "authors" else (q_ours, jac, jdot)
        qd_ours = np.einsum("bij,bj->bi", j, vt)
        m_o, g_o, com_o, _ = pool.priors(own.numpy(), np.zeros_like(qd_ours), inverse=False)
        _, h_o, _, _ = pool.priors(own.numpy(), qd_ours, inverse=False)
        jt = np.swapaxes(j, -1, -2)
        m_o_t = jt @ m_o @ j
        g_o_t = np.einsum("bij,bj->bi", jt, g_o)
        h_o_t = np.einsum("bij,bj->bi", jt, h_o + np.einsum("bij,bj->bi", m_o, np.einsum("bij,bj->bi", j_dot, vt)))
        fk = torch.from_numpy(keypoint_positions(char, own.numpy()))
        rows.append({"label": label, "mass": char.total_mass, "mass_theirs": body.total_mass,
                     "com_mm": float(np.linalg.norm(com_o - com_t, axis=-1).max() * 1000),
                     "m_rel": rel(m_o_t, m_t), "g_rel": rel(g_o_t, g_t), "h_rel": rel(h_o_t, h_t),
                     "fk_mm": float((fk - fk_theirs).norm(dim=-1).max() * 1000), "poses": qt.shape[0]})
    urdf_char = Character(urdf=urdf)
    m_body = PriorsPool(urdf_char, root_angular_velocity="body").priors(q_ours.numpy(), np.zeros((len(qt), 66)),
                                                                        inverse=False)[0]
    m_world = PriorsPool(urdf_char, root_angular_velocity="world").priors(q_ours.numpy(), np.zeros((len(qt), 66)),
                                                                          inverse=False)[0]
    rows[0]["frame_rel"] = rel(m_world, m_body)
    rows[0]["yaw"] = (float(m_body[0, 5, 5]), float(m_world[0, 5, 5]))
    same = torch.from_numpy(keypoint_positions(Character(), q_theirs.numpy()))
    rows[0]["same_numbers_mm"] = float((same - fk_theirs).norm(dim=-1).max() * 1000)
    return rows


def untrained_tracking(authors: Namespace, data: dict) -> dict:
    """PD-only, untrained, the truth as the observation: mean keypoint error (mm) at frames 1 / 5 / 10 / 20."""
    truth_t = to_authors(data["q"])
    run = run_authors(authors, truth_t, truth_t, data["contacts"], use_osd=False)
    u = authors.utils
    b = truth_t.shape[0]

    def err(q_theirs_frames):  # (B, 20, 67) their convention -> mean error (mm) at the four frames
        p = u.forward_kinematics(b * 20, q_theirs_frames.reshape(b * 20, -1).float(), u.bone_length_h36m)
        g = u.forward_kinematics(b * 20, truth_t[:, 1:].reshape(b * 20, -1).float(), u.bone_length_h36m)
        e = (p - g).norm(dim=-1).mean(-1).reshape(b, 20).mean(0) * 1000
        return [float(e[k - 1]) for k in (1, 5, 10, 20)]

    torch.manual_seed(0)
    system = our_system(ROWS["PD-only"])
    with torch.no_grad():
        ours = system.rollout(data["q"].float())["q"][:, 1:]
    return {"theirs": err(run["q"]), "ours": err(to_authors(ours)),
            "theirs_pelvis": [float(run["q"][:, k - 1, 2].mean()) for k in (1, 5, 10, 20)],
            "ours_pelvis": [float(ours[:, k - 1, 2].mean()) for k in (1, 5, 10, 20)]}


# ---- report -----------------------------------------------------------------------------------------------
def commit(path: Path) -> str:
    with contextlib.suppress(Exception):
        out = subprocess.run(["git", "-C", str(path), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
        if out.returncode == 0:
            dirty = subprocess.run(["git", "-C", str(path), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True)
            return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    return "unknown (not a git checkout)"


def report(args, data, loops, whole, priors, tracking) -> str:
    from osdbench.jobs.bench.timing import machine

    cpu = machine("cpu")["cpu"]
    lines = ["# Our loop beside the authors' own (issue 53)", "",
             f"Command: `python tools/authors_parity.py --authors-snapshot {args.authors_snapshot_label} "
             f"--pytorch3d {args.pytorch3d_label}`", "",
             "OSDCAP_SNAPSHOT: a clone of github.com/cuongle1206/OSDCap; PYTORCH3D_SNAPSHOT: of "
             "github.com/facebookresearch/pytorch3d (its `pytorch3d/transforms` is read, pure Python).", "",
             f"osdbench {commit(REPO)}; the authors' snapshot {args.authors_commit}; pytorch3d "
             f"{args.pytorch3d_commit}; CPU: "
             f"{cpu}; torch {torch.__version__}, float32.", "",
             f"Inputs: {len(data['names'])} CMU walks of the test split ({', '.join(data['names'])}), {FRAMES} frames, "
             "dt = 1/30, in their body frame and Euler axes (`to_authors`). Their RBDL calls are answered by "
             "Pinocchio in RBDL's floating-base conventions (`osdbench/simulators/floating_base.py`).", "",
             "## (a) The loops with their network's outputs and priors substituted into ours", "",
             "Largest root-relative keypoint difference (mm, their FK) over the first k frames, from their start.", "",
             "| row | variant | k = 1 | k = 5 | k = 10 | k = 20 |", "|---|---|---|---|---|---|"]
    for r in loops:
        lines.append(f"| {r['row']} | {r['variant']} | " + " | ".join(f"{v:.4f}" for v in r["mm"]) + " |")
    lines += ["", "## (c) The whole loops: nothing substituted but their start", "",
              "Ours as shipped (the authors' network, gain and body frame are the defaults) with their URDF given "
              "(`character.urdf=PATH`), their OSDNet's parameters copied one to one (`osdbench/method/authors_net.py`, "
              "`AUTHORS_PARAMETERS`), from their start and their first contacts; our own forward kinematics, "
              "priors, features and loop. Largest root-relative keypoint difference (mm) over the first k frames, "
              "per clip. Not copied: their start's maps and offset (`q_mapp`, `qd_mapp`, `qd_bias`, `offset`: the "
              "start is given as theirs), their bones (ours are the same Human3.6M average, in per-bone log scales) "
              "and, PD-only, the H and C it does not use. What remains on the second clip is their centre-of-mass "
              "input: their `get_dynamics` gives every sequence batch element 0's (`common/utils.py:113`); ours "
              "is each sequence's own, and with theirs reproduced the second clip agrees too.", "",
              "| row | variant | clip | values copied / theirs | k = 1 | k = 5 | k = 10 | k = 20 |",
              "|---|---|---|---|---|---|---|---|"]
    for r in whole:
        lines.append(f"| {r['row']} | {r['variant']} | {r['clip']} | {r['copied']:,} / {r['theirs']:,} | "
                     + " | ".join(f"{v:.4f}" for v in r["mm"]) + " |")
    lines += ["", "## (b) The priors at the same physical poses: ours against their URDF", "",
              f"{priors[0]['poses']} poses (the walks' truth at frames 0, 5, 10, 15); ours taken into their "
              "coordinates by the change of body frame and Euler axes (J^T M J; J^T (h + M dJ/dt qd) at a velocity "
              "of 0.1 x the motion's). Relative differences are Frobenius / Euclidean norms over all poses.", "",
              "| our character | total mass (kg, theirs " + f"{priors[0]['mass_theirs']:.3f}) | centre of mass (mm) | "
              "M | gravity h(q, 0) | h(q, qd) | joint placements: keypoints (mm) |", "|---|---|---|---|---|---|---|"]
    for r in priors:
        lines.append(f"| {r['label']} | {r['mass']:.3f} | {r['com_mm']:.2e} | {r['m_rel']:.2e} | {r['g_rel']:.2e} | "
                     f"{r['h_rel']:.2e} | {r['fk_mm']:.2e} |")
    lines += ["", f"The root's angular velocity read in the world frame (``dynamics.priors.root_angular_velocity: "
              f"world``, ours before) instead of the root frame (RBDL's, the default) changes M by "
              f"{priors[0]['frame_rel']:.1%} (their URDF read in; the yaw inertia at the first pose "
              f"{priors[0]['yaw'][0]:.2f} kg m^2 in the root frame, {priors[0]['yaw'][1]:.2f} in the world frame).", "",
              "The M of their URDF depends on the Euler axes: each z and x revolute link carries 0.1 kg m^2 "
              "(on 1e-5 kg) and turns with its chain's first or second Euler rate, about an axis that differs "
              "between the two conventions; with that inertia removed from both (third row) M agrees to float64 "
              "rounding. The centre of mass and gravity agree with their URDF read in; M and h(q, qd) will when our "
              "joints turn about their axes (a departure still open: docs/decisions.md).", "",
              "The keypoints column compares our Pinocchio keypoint frames with their forward kinematics "
              "(`bone_length_h36m`) at the same pose. The same 67 numbers read in the other convention put the "
              f"keypoints up to {priors[0]['same_numbers_mm']:.0f} mm apart: the two body frames differ (theirs x "
              "left, y up, z forward; ours x right, y forward, z up) and so do the Euler axes.", "",
              "## (d) PD-only, untrained, the truth as the observation", "",
              "Mean keypoint error (mm) and mean root height (m) at frames 1 / 5 / 10 / 20.", "",
              "| loop | error 1 | 5 | 10 | 20 | root height 1 | 5 | 10 | 20 |", "|---|---|---|---|---|---|---|---|---|"]
    for who in ("theirs", "ours"):
        lines.append(f"| {who} | " + " | ".join(f"{v:.1f}" for v in tracking[who]) + " | "
                     + " | ".join(f"{v:.2f}" for v in tracking[f"{who}_pelvis"]) + " |")
    lines += ["", "Each loop with its own untrained network (the same architecture, different random draws), ours "
              "as shipped without a URDF (our proxy's masses, their body frame): what each does before training, "
              "not a parity figure.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--authors-snapshot", required=True, type=Path, help="a snapshot of cuongle1206/OSDCap")
    ap.add_argument("--pytorch3d", required=True, type=Path, help="a source snapshot of facebookresearch/pytorch3d")
    ap.add_argument("--authors-commit", default=None, help="their commit, when the snapshot is not a git checkout")
    ap.add_argument("--pytorch3d-commit", default=None, help="pytorch3d's commit, when not a git checkout")
    ap.add_argument("--out", type=Path, default=REPO / "reports" / "authors_parity.md")
    args = ap.parse_args(argv)
    args.authors_commit = args.authors_commit or commit(args.authors_snapshot)
    args.pytorch3d_commit = args.pytorch3d_commit or commit(args.pytorch3d)
    args.authors_snapshot_label, args.pytorch3d_label = "OSDCAP_SNAPSHOT", "PYTORCH3D_SNAPSHOT"
    torch.set_num_threads(1)
    authors = import_authors(args.authors_snapshot.resolve(), args.pytorch3d.resolve())
    data = walks()
    urdf = args.authors_snapshot.resolve() / "common" / "smpl_human.urdf"
    loops = compare_loops(authors, data, urdf)
    whole = compare_whole_loops(authors, data, urdf)
    priors = compare_priors(authors, data, urdf)
    tracking = untrained_tracking(authors, data)
    text = report(args, data, loops, whole, priors, tracking)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
