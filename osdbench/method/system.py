"""The OSDCap closed loop: one frame t -> t+1 for B sequences at once (paper eq. 3-10).

Fusing rows (a filter that supplies a Kalman gain), :meth:`OSDSystem._fusing_step`::

    q_{t+1|t}   = q_{t|t} (+) qd_t dt                                      predict          (eq. 4)
    M, h        = Pinocchio priors at (q_{t|t}, qd_t)                      priors           (detached)
    q_hat'      = C lowpass(reset(q_hat_{t+1}))                            observation
    OSDNet      -> PD gains, inertia bias, contacts, forces, Jacobian, embedding              network
    K           = filter.gain(features of eq. 5, embedding)               gain             (eq. 5)
    q_{t+1|t+1} = q_{t+1|t} + K (q_hat' - H q_{t+1|t})                    update           (eq. 3)
    qd_{t+1}    = PD toward q_{t+1|t+1} + contact forces -> forward dynamics -> velocity    (eq. 7-10)

Tracking rows (no fusing filter: PD-only and PD behind a kinematic filter), :meth:`OSDSystem._tracking_step`:
the PD target is the (low-passed) observation and the output the simulated pose. Without dynamics the
output is the pre-filtered observation (:meth:`OSDSystem.rollout`).

The variants (reset rule, innovation form: ``loop_rules.py``; sub-step error rule: the dynamics'
integrator) are objects chosen at construction; the step has no branches on mode strings beyond the
two network-input forms of ``osdbench/core/features.py``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, fields, replace
from typing import Any

import torch
from omegaconf import OmegaConf
from torch import nn
from torch.nn import functional as F

import osdbench.filters  # noqa: F401  (registers the filters)
import osdbench.simulators  # noqa: F401  (registers the dynamics)
from osdbench.core import authors_frame, features, state
from osdbench.core.skeleton import CONTACT_KEYPOINTS, bone_length_shares
from osdbench.method.authors_net import AuthorsOSDNet
from osdbench.method.loop_rules import AFTER_GAP_RULES, INNOVATIONS, RESET_RULES, LoopStart, observed_after_gap
from osdbench.method.model import OSDNet
from osdbench.plumbing.registry import DYNAMICS, FILTERS
from osdbench.plumbing.run_config_upgrades import upgrade
from osdbench.simulators.contacts import (
    foot_jacobians,
    lowest_foot_height,
    rule_contact_logit,
    stance_height,
    stance_slip_velocity,
)
from osdbench.simulators.kinematics import ForwardKinematics
from osdbench.speed import symmetric_fold

FOOT_POINTS = tuple(k for foot in CONTACT_KEYPOINTS for k in foot)


class ConfigurationError(ValueError):
    pass


@dataclass
class LoopState:
    """What the loop carries between frames (all (B, ...))."""

    q: torch.Tensor          # q_{t|t} (B, 67)
    qd: torch.Tensor         # qd_t (B, 66)
    q_prev: torch.Tensor     # q_{t-1|t-1}
    q_prior: torch.Tensor    # q_{t|t-1}
    feet: torch.Tensor       # foot points of q_{t|t} (B, 6, 3)
    gain_state: Any = None
    t: torch.Tensor | int = 0  # loop step of each sequence, a (B,) long tensor (a tensor so torch.compile does not
                               # specialise on it; per sequence: ``model.after_gap: restart`` restarts some)
    obs_lp: torch.Tensor | None = None  # the complementary low-passed observation of frame t (B, 67)
    contacts: torch.Tensor | None = None         # contact probabilities of the last step (B, 2)
    last_obs_diff: torch.Tensor | None = None    # observation - q of the last step (B, 67) (authors' gain input)
    last_innovation: torch.Tensor | None = None  # innovation of the last step (B, 67)
    subject: torch.Tensor | None = None          # the sequences' bone log scales (B, 26); None = average bones
    unobserved: torch.Tensor | None = None       # (B, 1) frames predicted since the last observation (0: t observed)
    obs_feet: torch.Tensor | None = None         # foot points of the last observation (B, 6, 3), read by the contact
                                                 # prior on the observation (``model.contact_prior_feet``)
    prev_keypoints: torch.Tensor | None = None   # keypoints of q_{t-1} (B, 26, 3), read by the authors' contact
                                                 # input (``model.heads: authors``): how far the legs moved

    def where(self, mask: torch.Tensor, other: LoopState) -> LoopState:
        """This state with ``other``'s (the same batch) in the sequences where ``mask`` (B, 1) is true; the
        sequences' bones are kept."""
        def pick(a, b):
            if a is None or not torch.is_tensor(a):
                return a
            return torch.where(mask.reshape(-1, *([1] * (a.dim() - 1))), b, a)
        return LoopState(**{f.name: getattr(self, f.name) if f.name == "subject" else
                            pick(getattr(self, f.name), getattr(other, f.name)) for f in fields(self)})


@dataclass
class Frame:
    """What one step reads before its own choices: the prediction, the observation and the body at q_t."""

    q_pred: torch.Tensor          # q_{t+1|t} (B, 67)
    obs: torch.Tensor             # observation of frame t+1 in q_pred's quaternion hemisphere (B, 67)
    observed: torch.Tensor        # (B, 1) bool: the observation exists (no update where it does not)
    host: tuple                   # (q, qd) on the host for Pinocchio
    priors: tuple | None          # (M, h, COM, (M + eps I)^-1) when the network reads them, else None
    keypoints: torch.Tensor | None  # (B, 26, 3) keypoints of q_t (the authors' state vector)
    feet: torch.Tensor            # (B, 6, 3) foot points of q_t
    feet_features: torch.Tensor   # (B, 36) their positions and velocities
    obs_feet: torch.Tensor | None = None  # (B, 6, 3) foot points of the observation of frame t+1, when the contact
                                          # prior reads the observation's feet


@dataclass
class Differences:
    """The fusing step's differences (B, 67) each: observation - q_t, the innovation feature, the evolution
    q_t - q_{t-1}, the update q_t - q_{t|t-1}, raw observation - q_t (None where the form has none)."""

    obs: torch.Tensor
    innovation: torch.Tensor
    evolution: torch.Tensor | None = None
    update: torch.Tensor | None = None
    raw_obs: torch.Tensor | None = None


class OSDSystem(nn.Module):
    """Filter + dynamics + OSDNet + FK for one ablation row, each built from its own config section."""

    def __init__(self, filter: dict, dynamics: dict, model: dict, fps: float, character_inertia: str,
                 compile: bool, character_urdf: str | None, character_frame: str):
        super().__init__()
        self.dt = 1.0 / float(fps)
        self.dynamics = DYNAMICS.build(dynamics, provided={"character_inertia": character_inertia,
                                                           "character_urdf": character_urdf,
                                                           "character_frame": character_frame})
        #: the loop's state in the authors' body frame and Euler axes (``character.frame: authors``): the data and
        #: the outputs are ours, converted at the loop's edge (init_loop, step); a controller that owns its loop
        #: (quamo) and the rows without a loop read ours
        self.authors_frame = character_frame == "authors" and bool(self.dynamics.simulates)
        # what the networks read (osdbench/core/features.py) and the loop's variants (loop_rules.py)
        self.state_input = model["state_input"]
        self.gain_input = model["gain_input"]
        self.innovation = INNOVATIONS[model["innovation"]]()
        self.reset_rule = RESET_RULES[model["reset"]["rule"]](model["reset"]["threshold"])
        self.after_gap = AFTER_GAP_RULES[model["after_gap"]]()
        self.reference_after_gap = str(model["reference_after_gap"])
        self.root_position = str(model["root_position"])
        state_dim = features.state_vector_dim(self.state_input)
        #: the GRU reads the mass matrix with the authors' gain input when the trunk does
        self.gain_reads_mass = self.gain_input == "authors" and bool(model["feed_mass_matrix"])
        #: the gain also reads the sizes of its observation differences (features.difference_sizes)
        self.gain_reads_sizes = bool(model["gain_reads_sizes"])
        #: the gain also reads how many frames the loop has predicted since its last observation
        self.gain_reads_gap = bool(model["gain_reads_gap"])
        #: where the contact and force heads see the feet from (features.feet_features)
        self.feet_frame = str(model["feet_frame"])
        unit = model["feet_unit"]  # None: m and m/s
        self.feet_unit = None if unit is None else float(unit)
        #: the contact logit's prior: none (the head alone) or the paper's rule on the loop's feet
        self.contact_prior = str(model["contact_prior"])
        self.contact_prior_rule = model["contact_prior_rule"]  # read with paper_rule only
        #: whose feet the rule reads: the loop's own at q_t (``loop``) or the newest observation's (``observation``)
        self.contact_prior_feet = str(model["contact_prior_feet"])
        #: the contact head's sigmoid temperature (the authors' 0.1)
        self.contact_temperature = float(model["contact_temperature"])
        #: whose OSDNet: ``authors`` (common/networks.py: two-layer heads, the 73-value contact input) | ``ours``
        self.heads = str(model["heads"])
        feature_dim = features.gain_input_dim(self.gain_input, state_dim) + (
            features.SIZES if self.gain_reads_sizes else 0) + (features.GAP if self.gain_reads_gap else 0)
        provided = {"feature_dim": feature_dim + (state.QD_DIM ** 2 if self.gain_reads_mass else 0),
                    "embedding_dim": int(model["hidden"]), "gru_size": int(model["gru_size"]),
                    "reads_mass_matrix": self.gain_reads_mass}
        self.filter = FILTERS.build(filter, provided=provided)
        if self.filter.fuses and not self.dynamics.simulates:
            raise ConfigurationError(
                f"filter={self.filter.name} fuses a physics prediction with the observation: it needs "
                f"dynamics=pd or dynamics=pd_inertia_bias (got dynamics={self.dynamics.name}); a kinematic "
                "filter (or filter=none) runs before any dynamics")
        # learned bone lengths belong to the rows that train (the TRACE-like rows keep the Human3.6M average)
        trains = self.has_loop or self.filter.learned
        self.fk = ForwardKinematics(learn_bone_lengths=bool(model["learn_bone_lengths"]) and trains)
        #: subject: each sequence's own bones (its ``bone_log_scale``) in the loop, the loss and the metrics;
        #: average: the proxy's average bones for every sequence
        self.skeleton = str(model["skeleton"])
        self.net = None
        if self.dynamics.simulates:
            self._build_body_model(model, state_dim)
        if self.filter.fuses:  # observation / adaptation matrices (trained, fixed at test; or held at I)
            learn = bool(model["learn_observation_matrices"])
            self.H = nn.Parameter(torch.eye(state.Q_DIM), requires_grad=learn)
            self.C = nn.Parameter(torch.eye(state.Q_DIM), requires_grad=learn)
        #: the estimator's root path rescaled by the subject's size
        self.root_scale = str(model["root_scale"])
        self.root_scale_power = float(model["root_scale_power"])
        self.register_buffer("_bone_shares", torch.from_numpy(bone_length_shares()).float(), persistent=False)
        #: the state a sequence starts from (built last, so its learned parameters' draws leave the other layers'
        #: initialisation as it was)
        self.start = LoopStart(model["initial_state"], model["initial_velocity"], self.dt)
        # `compile=true`: the closed-loop step through torch.compile (Pinocchio runs inside it, as graph breaks)
        # (automatic dynamic shapes: a batch-size change recompiles once, then the batch dim is symbolic)
        self._compiled = bool(compile)
        self._step = torch.compile(self._step_eager) if self._compiled else self._step_eager

    @classmethod
    def from_config(cls, cfg) -> OSDSystem:
        """From a composed root config: its ``filter``, ``dynamics`` and ``model`` sections, the data's rate
        (``dataset.fps``), ``character.inertia``, ``character.urdf``, ``character.frame`` and ``compile``."""
        cfg = upgrade(copy.deepcopy(cfg))  # a run's config of before a key: what it meant then
        section = lambda node: OmegaConf.to_container(node, resolve=True)  # noqa: E731
        return cls(filter=section(cfg.filter), dynamics=section(cfg.dynamics), model=section(cfg.model),
                   fps=float(cfg.dataset.fps), character_inertia=str(cfg.character.inertia),
                   character_urdf=cfg.character.urdf, character_frame=str(cfg.character.frame),
                   compile=bool(cfg.compile))

    def _build_body_model(self, model: dict, state_dim: int) -> None:
        """OSDNet, the complementary low-pass and the training noise of the rows that simulate."""
        dyn = self.dynamics
        if self.heads == "authors":
            self.net = AuthorsOSDNet(state_dim, hidden=int(model["hidden"]), n_layers=int(model["n_layers"]),
                                     head_width=int(model["head_width"]),
                                     feed_mass_matrix=bool(model["feed_mass_matrix"]), inertia_bias=dyn.inertia_bias)
        else:
            self._build_our_net(model, state_dim)
        # complementary low-pass on the observed joint angles (authors: learnable alpha, init 0.9)
        alpha = model["complementary_alpha"]
        self.comp_alpha = None if alpha is None else nn.Parameter(
            torch.tensor(float(alpha)), requires_grad=bool(model["complementary_learnable"]))
        self.observation_noise = float(model["observation_noise"])
        noise_mask = torch.ones(state.Q_DIM)
        noise_mask[state.ROOT_QUAT_W] = 0.0  # the authors leave the quaternion's w noise-free
        self.register_buffer("noise_mask", noise_mask, persistent=False)

    def _build_our_net(self, model: dict, state_dim: int) -> None:
        dyn = self.dynamics
        # the Jacobian head starts at the rest pose's Jacobians (jacobian: predicted) or near zero
        rest_j = (foot_jacobians(dyn.character, state.identity_q(1, dtype=torch.float64))[0].float()
                  if dyn.contacts.starts_at_rest_pose else None)
        self.net = OSDNet(state_dim, hidden=int(model["hidden"]), n_layers=int(model["n_layers"]),
                          feed_mass_matrix=bool(model["feed_mass_matrix"]), inertia_bias=dyn.inertia_bias,
                          inertia_bias_scale=float(model["inertia_bias_scale"]),
                          # the authors' foot forces are accelerations (vertical bias 9.81), scaled by the
                          # mass in the dynamics; otherwise forces in newtons (bias 9.81 m_total)
                          total_mass=1.0 if dyn.force_per_unit_mass else dyn.total_mass,
                          rest_jacobian=rest_j)

    @property
    def has_loop(self) -> bool:
        """True when the row runs a closed loop: the physics (``simulates``) or a kinematic controller that owns
        its loop (``drives_loop``: ``dynamics=quamo``); False for the observation through a filter alone."""
        return bool(self.dynamics.simulates or self.dynamics.drives_loop)

    @property
    def trainable(self) -> bool:
        return self.net is not None or self.filter.learned or bool(self.dynamics.drives_loop)

    @property
    def online(self) -> bool:
        return self.filter.online

    @property
    def compiled(self) -> bool:
        """True when the step runs through torch.compile (``compile=true``). (A flag, not ``self._step is not
        self._step_eager``: every attribute access makes a new bound method, so that test is always true.)"""
        return self._compiled

    # ---------------------------------------------------------------------------------------
    def subject_bones(self, subject: torch.Tensor | None) -> torch.Tensor | None:
        """What the loop's forward kinematics use of the sequences' bone log scales ``subject`` (B, 26):
        them with ``model.skeleton=subject``, None (the average proxy) with ``average`` or when not given."""
        return subject if self.skeleton == "subject" else None

    def sized_observation(self, obs: torch.Tensor, subject: torch.Tensor | None) -> torch.Tensor:
        """The observation (B, T, 67) or (B, 67) as the loop reads it: with ``model.root_scale: subject`` its root's
        horizontal path multiplied by s ** ``root_scale_power``, s the body size of the sequences' bone log scales
        ``subject`` (B, 26) (``bone_length_shares``), about the origin (the recording's first frame, where the
        alignment puts the estimate on the truth): a monocular estimator that assumes an average body places a
        subject of size s at 1 / s of its distance, so its path is 1 / s long (docs/decisions.md). Not the
        authors': their loop has one learned skeleton, not the subject's size. ``none`` (the default), or no
        ``subject``: as given."""
        if self.root_scale == "none" or subject is None:
            return obs
        size = (self._bone_shares.to(obs) * subject.to(obs).exp()).sum(-1) ** self.root_scale_power  # (B,)
        return state.scale_root_horizontal(obs, size.reshape(-1, *([1] * (obs.dim() - 2))))

    def keypoints(self, q: torch.Tensor, subject: torch.Tensor | None = None) -> torch.Tensor:
        """Keypoints (B, ..., 26, 3) of states q (B, ..., 67) on the sequences' skeletons ``subject`` (B, 26)
        (per ``model.skeleton``): what the loss and the metrics compare with the ground truth."""
        return self.fk(q, subject=self.subject_bones(subject))

    # ---- the loop's body frame (character.frame) -----------------------------------------------
    def to_loop(self, q: torch.Tensor) -> torch.Tensor:
        """A state (..., 67) in our convention -> the loop's (the authors' body frame and Euler axes with
        ``character.frame: authors``; as given otherwise)."""
        # (in float64: the Euler angles' asin and atan2 are steep near gimbal lock, and a row that flails in
        # training reaches it; in float32 its gradient went non-finite, cKF 1/100 at step 27)
        return authors_frame.to_authors(q.double()).to(q.dtype) if self.authors_frame else q

    def from_loop(self, q: torch.Tensor) -> torch.Tensor:
        """A loop state (..., 67) -> our convention (the inverse of :meth:`to_loop`)."""
        return authors_frame.from_authors(q.double()).to(q.dtype) if self.authors_frame else q

    def loop_pose(self, ls: LoopState) -> torch.Tensor:
        """The pose (B, 67) of a loop state, in our convention."""
        return self.from_loop(ls.q)

    def start_velocity(self, ls: LoopState, obs0: torch.Tensor, obs1: torch.Tensor) -> torch.Tensor:
        """``model.initial_velocity`` of a loop started at ``ls`` from observations obs0, obs1 (B, 67, ours)."""
        return self.start.velocity(ls.q, self.to_loop(obs0), self.to_loop(obs1))

    def _loop_fk(self, q: torch.Tensor, subject: torch.Tensor | None, keypoints=None) -> torch.Tensor:
        """World keypoints (B, K, 3) of a loop state: the bones turned into the loop's body frame (no conversion of
        q; the same keypoints as our FK of ``from_loop(q)``)."""
        if not self.authors_frame:
            return self.fk(q, keypoints, subject=subject)
        return self.fk(q, keypoints, subject=subject, frame=authors_frame.frame_rotation(q).T)

    def _feet(self, q: torch.Tensor, subject: torch.Tensor | None) -> torch.Tensor:
        return self._loop_fk(q, subject, FOOT_POINTS)

    def init_loop(self, obs0: torch.Tensor, subject: torch.Tensor | None = None,
                  obs1: torch.Tensor | None = None) -> LoopState:
        """Start from the (pre-filtered) first observation (B, 67) (and the second, obs1 (B, 67), which
        ``model.initial_velocity`` may read; None: none), as ``model.initial_state`` says (``LoopStart``);
        ``subject`` (B, 26): the sequences' bone log scales (used with ``model.skeleton=subject``)."""
        subject = self._subject(subject, obs0)
        if self.dynamics.drives_loop:  # the controller's own state (dynamics=quamo)
            return self.dynamics.start(obs0, self._root_relative_keypoints(obs0, subject))
        return self._start(self.to_loop(obs0), subject, None if obs1 is None else self.to_loop(obs1))

    def _subject(self, subject: torch.Tensor | None, like: torch.Tensor) -> torch.Tensor | None:
        subject = self.subject_bones(subject)
        return None if subject is None else subject.to(like)

    def _start(self, obs0: torch.Tensor, subject: torch.Tensor | None, obs1: torch.Tensor | None = None
               ) -> LoopState:
        """:meth:`init_loop` on observations already in the loop's convention."""
        q0 = self.start.pose(obs0)
        qd0 = self.start.velocity(q0, obs0, obs1)
        gs = self.filter.init_gain_state(q0.shape[0], q0.device, q0.dtype) if self.filter.fuses else None
        t0 = torch.zeros(q0.shape[0], dtype=torch.long, device=q0.device)
        zeros = q0.new_zeros(q0.shape[0], state.Q_DIM)
        # distinct tensors (not q0 three times): torch.compile guards on aliasing and would recompile
        feet0 = self._feet(q0, subject)
        # the low-pass starts from the first observation as it arrived (the authors' qh_pre = qh_0), not from q0
        return LoopState(q0, qd0, q0.clone(), q0.clone(), feet0, gs, t0, obs0.clone(),
                         contacts=q0.new_zeros(q0.shape[0], features.N_CONTACTS), last_obs_diff=zeros,
                         last_innovation=zeros.clone(), subject=subject, unobserved=q0.new_zeros(q0.shape[0], 1),
                         obs_feet=feet0.clone() if self._prior_reads_observation else None,
                         prev_keypoints=self._loop_fk(q0, subject) if self.heads == "authors" else None)

    def step(self, ls: LoopState, obs_next: torch.Tensor, valid_next: torch.Tensor | None = None
             ) -> tuple[LoopState, dict]:
        """One frame of the closed loop; obs_next (B, 67) is the pre-filtered observation of frame t+1,
        valid_next (B,) 1 where it exists, 0 where it is missing (no Kalman update: the filtered state is
        the prediction). None = all observed.

        Returns the new loop state and a dict of (B, ...) outputs: q, q_pred (B, 67), qdd (B, 66),
        contact_logit (B, 2), k_diag (B, 67) or None.
        """
        if self.dynamics.drives_loop:  # it tracks the observation as given (a missing one is held: the data's rule)
            new = self.dynamics.step(ls, obs_next, self.dt)
            return new, {"q": new.q}
        if valid_next is None:
            valid_next = torch.ones(obs_next.shape[0], dtype=obs_next.dtype, device=obs_next.device)
        new, out = self._loop_step(ls, self.to_loop(obs_next), valid_next)
        if self.authors_frame:  # the poses back in our convention (the velocities, qdd and K stay the loop's)
            out = {**out, "q": self.from_loop(out["q"]), "q_pred": self.from_loop(out["q_pred"])}
        return new, out

    def _loop_step(self, ls: LoopState, obs_next: torch.Tensor, valid_next: torch.Tensor) -> tuple[LoopState, dict]:
        """:meth:`step` on an observation in the loop's convention; its outputs in the loop's convention."""
        ls = self.after_gap(ls, obs_next, valid_next, lambda obs: self._start(obs, ls.subject))
        if self.compiled and not torch.is_grad_enabled():  # the graph reads the folded weights, never builds them
            symmetric_fold.refresh(self)
        # (Pinocchio stays inside the compiled function, as graph breaks: passing its outputs in as graph
        # inputs was ~0.03 ms a frame faster but corrupted the heap in compiled training, torch 2.13)
        return self._step(ls, obs_next, valid_next)

    def _step_eager(self, ls: LoopState, obs_next: torch.Tensor, valid: torch.Tensor) -> tuple[LoopState, dict]:
        frame = self._frame(ls, obs_next, valid)
        if self.filter.fuses:
            return self._fusing_step(ls, frame, valid)
        return self._tracking_step(ls, frame)

    # ---- the two steps, in the order of the method ------------------------------------------
    def _fusing_step(self, ls: LoopState, f: Frame, valid: torch.Tensor) -> tuple[LoopState, dict]:
        q = ls.q
        hq = F.linear(f.q_pred, self.H.to(f.q_pred))                          # H q_{t+1|t}
        obs, qd = self.reset_rule(f.obs, q, f.q_pred, hq, ls.qd, f.observed)
        obs_lp = self._low_pass(ls.obs_lp, obs)
        obs_c = self._conditioned(obs_lp)                                      # C q_hat (+ training noise)
        d = self._differences(ls, obs_c, hq, f.obs)
        x = self._state_vector(ls, qd, f, obs_c, d.raw_obs)
        net = self._network(x, ls, f)
        k, gain_state = self._gain(ls, x, qd, d, net, f)                       # eq. 5
        gate = valid[:, None].to(k)  # a missing observation: no update, K (valid x) = (valid K) x
        innovation = self.innovation.innovation(obs_c, hq, d.innovation if self.gain_input == "authors" else None)
        q_upd = self.innovation.update(f.q_pred, k, innovation * gate)                # eq. 3
        q_filt = self._stand_on_ground(self._root_position_rule(q_upd, obs_c, gate), net, ls.subject)
        qd_new, qdd, _, rho = self._simulate(ls, f, net, q_start=f.q_pred, q_target=q_filt, qd=qd, end_pose=False,
                                             qd_ref=self._damping_reference(ls, f, q_filt, valid))
        qd_new = self._plant_feet(q_filt, qd_new, rho, ls.subject)
        new = self._next_state(ls, f, q_filt, qd_new, obs_lp, rho, gain_state, d.obs, d.innovation)
        k_diag = torch.diagonal(k, dim1=-2, dim2=-1) * gate
        return new, self._outputs(f, q_filt, qdd, net, k_diag)

    def _tracking_step(self, ls: LoopState, f: Frame) -> tuple[LoopState, dict]:
        q, qd = ls.q, ls.qd
        if self.reset_rule.in_tracking_loop:
            obs, qd = self.reset_rule(f.obs, q, f.q_pred, q, qd, f.observed)
        else:
            obs = f.obs
        obs_lp = self._low_pass(ls.obs_lp, obs)
        x = self._state_vector(ls, qd, f, obs_lp, None)
        net = self._network(x, ls, f)
        # the PD tracks the (low-passed) observation (the sub-step rule picks the start pose and the output)
        rule = self.dynamics.integrator.error_rule
        qd_new, qdd, q_end, rho = self._simulate(ls, f, net, q_start=rule.tracking_start(q, f.q_pred),
                                                 q_target=obs_lp, qd=qd, end_pose=True,
                                                 qd_ref=self.dynamics.damping_reference(obs_lp, ls.obs_lp, self.dt))
        q_next = self._stand_on_ground(rule.tracking_output(q_end, f.q_pred), net, ls.subject)
        qd_new = self._plant_feet(q_next, qd_new, rho, ls.subject)
        new = self._next_state(ls, f, q_next, qd_new, obs_lp, rho, None, ls.last_obs_diff, ls.last_innovation)
        return new, self._outputs(f, q_next, qdd, net, None)

    # ---- the parts of a step ----------------------------------------------------------------
    def _frame(self, ls: LoopState, obs_next: torch.Tensor, valid: torch.Tensor) -> Frame:
        """Predict (eq. 4), align the observation with the prediction, and read the body at q_t."""
        dyn = self.dynamics
        q_pred = dyn.integrator.predict(ls.q, ls.qd, self.dt)
        obs = state.align_quat_hemisphere(obs_next, q_pred)
        host = dyn.priors.host_state(ls.q, ls.qd)  # before this step queues any kernel (see RigidBodyPriors.step)
        # the authors' state vector and their contact input read the keypoints of q_t and the centre of mass
        authors_state = self.state_input == "authors" or self.heads == "authors"
        # the state vector carries the centre of mass / M: the priors before the network
        priors = dyn.priors.step(host) if authors_state or self.net.feed_mass_matrix else None
        keypoints = self._loop_fk(ls.q, ls.subject) if authors_state else None
        feet = keypoints[:, FOOT_POINTS] if authors_state else self._feet(ls.q, ls.subject)
        feet_features = features.feet_features(feet, ls.feet, state.root_position(ls.q), self.dt, self.feet_frame,
                                               self.feet_unit)
        obs_feet = self._feet(obs, ls.subject) if self._prior_reads_observation else None
        return Frame(q_pred, obs, valid[:, None] > 0.5, host, priors, keypoints, feet, feet_features, obs_feet)

    def _network(self, x: torch.Tensor, ls: LoopState, f: Frame) -> dict:
        """OSDNet's heads on the state vector x (B, state_dim), the contact logit (B, 2) divided by
        ``model.contact_temperature`` (the authors' sigmoid(logit / 0.1): an untrained head's contacts span most
        of (0, 1) instead of sitting at 0.5) and with the contact prior added."""
        net = self.net(x, self._contact_input(ls, f), self._mass_input(f))
        if self.contact_temperature != 1.0:
            net = {**net, "contact_logit": net["contact_logit"] / self.contact_temperature}
        return self._with_contact_prior(net, ls, f)

    def _contact_input(self, ls: LoopState, f: Frame) -> torch.Tensor:
        """What the contact and force heads read besides the embedding: the authors' 73 values (``model.heads:
        authors``: leg keypoints of q_t and how far they moved, leg angles, last contacts, centre of mass) or the
        feet's positions and velocities (36, ``ours``)."""
        if self.heads != "authors":
            return f.feet_features
        return features.authors_contact_input(f.keypoints, ls.prev_keypoints, ls.q, ls.contacts, f.priors[2])

    @property
    def _prior_reads_observation(self) -> bool:
        return self.contact_prior != "none" and self.contact_prior_feet == "observation"

    def _with_contact_prior(self, net: dict, ls: LoopState, f: Frame) -> dict:
        """With ``model.contact_prior: paper_rule``: the contact head's logit (B, 2) plus the paper's contact rule
        (:func:`rule_contact_logit`) on the loop's own feet (``model.contact_prior_feet: loop``, q_t against
        q_{t-1}) or the observation's (``observation``, frame t+1 against the last observation), so the contacts
        are informed from the first step and the head learns what the rule misses."""
        if self.contact_prior == "none":
            return net
        feet, before = (f.obs_feet, ls.obs_feet) if self._prior_reads_observation else (f.feet, ls.feet)
        prior = rule_contact_logit(feet, before, self.contact_prior_rule)
        return {**net, "contact_logit": net["contact_logit"] + prior.to(net["contact_logit"])}

    def _mass_input(self, f: Frame) -> torch.Tensor | None:
        return f.priors[0] if self.net.feed_mass_matrix else None

    def _low_pass(self, prev, obs):
        """Complementary filter on the joint angles: (1 - a) prev + a obs; root position and rotation from obs."""
        if self.comp_alpha is None:
            return obs
        a = self.comp_alpha.clamp(0.0, 1.0).to(obs)
        return state.with_joint_angles(obs, (1 - a) * prev + a * obs)

    def _conditioned(self, obs_lp: torch.Tensor) -> torch.Tensor:
        """C q_hat, with the authors' training noise (not on the quaternion's w), root quaternion normalised."""
        obs_c = F.linear(obs_lp, self.C.to(obs_lp))
        if self.training and self.observation_noise > 0:
            obs_c = obs_c + self.observation_noise * torch.randn_like(obs_c) * self.noise_mask.to(obs_c)
        return state.normalize_root_quat(obs_c)

    def _differences(self, ls: LoopState, obs_c, hq, obs_raw) -> Differences:
        """The frame's differences; in the authors' form the five product differences in one batched call, the
        evolution and update zero (w included) at a sequence's first step, as the authors start them (a product
        difference of no motion has w = 1)."""
        if self.gain_input != "authors":
            return Differences(*features.observation_differences("compact", obs_c, ls.q, hq))
        pairs = [(obs_c, ls.q), (obs_c, hq), (ls.q, ls.q_prev), (ls.q, ls.q_prior)]
        if self.state_input == "authors":
            pairs.append((obs_raw, ls.q))
        d = Differences(*features.product_differences(*pairs))
        started = torch.as_tensor(ls.t, device=obs_c.device).reshape(-1, 1) > 0
        return replace(d, evolution=d.evolution * started, update=d.update * started)

    def _state_vector(self, ls: LoopState, qd, f: Frame, obs, raw_diff) -> torch.Tensor:
        """OSDNet's input (B, state_dim): the authors' form reads the observation and velocity as they arrived
        (before the reset and low-pass) and the last contacts, the compact form ``obs`` (conditioned or
        low-passed) and the velocity ``qd`` after the reset."""
        if self.state_input == "authors":
            return features.state_vector("authors", ls.q, ls.qd, f.obs, f.keypoints, ls.contacts, f.priors[2],
                                         raw_diff)
        return features.state_vector("compact", ls.q, qd, obs)

    def _root_position_rule(self, q_upd: torch.Tensor, obs: torch.Tensor, observed: torch.Tensor) -> torch.Tensor:
        """``model.root_position``: ``filtered`` leaves the update q_upd (B, 67) as eq. 3 gives it; ``observed``
        puts the root's position at the observation's obs (B, 67) on observed frames (``observed`` (B, 1)), as a
        gain whose root-position rows are the identity would: the PD-tracked body has nothing to say about where
        the root is that the observation lacks (its prediction lags a moving root; docs/models.md)."""
        if self.root_position == "filtered":
            return q_upd
        return torch.where(observed > 0.5, state.with_root_position(q_upd, obs), q_upd)

    def _gain(self, ls: LoopState, x, qd, d: Differences, net: dict, f: Frame):
        """K (B, 67, 67) and the gain's recurrent state (eq. 5)."""
        gain_in = features.gain_input(self.gain_input, x, ls.q, qd, ls.q_prev, ls.q_prior, d.obs, d.innovation,
                                      ls.last_obs_diff, ls.last_innovation, d.evolution, d.update)
        if self.gain_reads_sizes:  # of the differences the form reads: the last frame's (authors) or this one's
            read = (ls.last_obs_diff, ls.last_innovation) if self.gain_input == "authors" else (d.obs, d.innovation)
            gain_in = torch.cat([gain_in, features.difference_sizes(*read)], -1)
        if self.gain_reads_gap:
            gain_in = torch.cat([gain_in, features.gap_length(ls.unobserved)], -1)
        return self.filter.gain(gain_in, net["embedding"], ls.gain_state, ls.t,
                                mass_matrix=f.priors[0] if self.gain_reads_mass else None)

    def _simulate(self, ls: LoopState, f: Frame, net: dict, q_start, q_target, qd, end_pose: bool, qd_ref):
        """PD toward q_target + contact forces -> forward dynamics -> velocity (eq. 7-10): (qd_{t+1}, mean
        qdd (B, 66), the sub-steps' end pose (B, 67), contact probabilities (B, 2)). ``qd_ref`` (B, 66): the
        velocity the damping pulls toward (None: toward rest, ``dynamics.control.damping: absolute``)."""
        dyn = self.dynamics
        # the priors here when the network did not need them: Pinocchio runs while a GPU works through the step
        m, h, _, m_inv = f.priors if f.priors is not None else dyn.priors.step(f.host)
        kp, kd = dyn.gains(net["raw_gains"])
        rho = torch.sigmoid(net["contact_logit"])
        jac = dyn.contacts.jacobians(dyn.character, ls.q, net["jacobian"], m)
        lam = dyn.contacts.force(jac, rho, net["force"])
        qd_new, qdd, q_end = dyn.velocity_update(q_start, q_target, qd, kp, kd, m, h, lam, net["m_bias"], self.dt,
                                                 end_pose=end_pose, m_inv=m_inv,
                                                 qd_ref=qd_ref)
        return qd_new, qdd, q_end, rho

    def _damping_reference(self, ls: LoopState, f: Frame, q_filt: torch.Tensor, valid: torch.Tensor):
        """The fusing step's damping reference (B, 66): the filtered target's velocity over the frame,
        (q_{t+1|t+1} - q_{t|t}) / dt, its Kalman correction included. With ``model.reference_after_gap:
        prediction``, on the first observed frame after missing ones the prediction's own, (q_{t+1|t} - q_{t|t}) /
        dt: the correction that closes a gap (the drift of several frames, applied at once) moves the state, and
        with relative damping it would otherwise become a velocity that the next prediction carries on."""
        target = self.dynamics.damping_reference(q_filt, ls.q, self.dt)
        if target is None or self.reference_after_gap == "target":
            return target
        back = observed_after_gap(valid, ls.unobserved)
        return torch.where(back, self.dynamics.damping_reference(f.q_pred, ls.q, self.dt), target)

    def _stand_on_ground(self, q: torch.Tensor, net: dict, subject) -> torch.Tensor:
        """With ``dynamics.contacts.ground``: the frame's estimate q (B, 67) with its root height moved so the feet
        the contact head puts down (``contacts``, :func:`stance_height`) or the lowest foot (``lowest_foot``,
        :func:`lowest_foot_height`) stand on z = 0: the contact as a constraint on the state, applied before the
        simulation takes it as its target."""
        rule = self.dynamics.contacts.ground
        if rule == "none":
            return q
        feet = self._feet(q, subject)
        point = self.dynamics.contacts.ground_point
        height = (lowest_foot_height(feet, point) if rule == "lowest_foot"
                  else stance_height(feet, torch.sigmoid(net["contact_logit"]), point))
        return state.shift_root_height(q, -height)

    def _plant_feet(self, q: torch.Tensor, qd: torch.Tensor, rho: torch.Tensor, subject) -> torch.Tensor:
        """With ``dynamics.contacts.no_slip``: the velocity qd (B, 66) the next prediction integrates from q
        (B, 67), its root's horizontal part corrected so the feet in contact (probabilities rho (B, 2)) do not
        slide (:func:`stance_slip_velocity`): the body moves by its legs while a foot is down."""
        if not self.dynamics.contacts.no_slip:
            return qd
        dyn = self.dynamics
        feet_next = self._feet(dyn.integrator.predict(q, qd, self.dt), subject)
        slip = stance_slip_velocity(self._feet(q, subject), feet_next, rho, self.dt)
        return qd - F.pad(slip, (0, state.QD_DIM - 3))

    @staticmethod
    def _next_state(ls, f: Frame, q_next, qd_new, obs_lp, rho, gain_state, obs_diff, innovation) -> LoopState:
        unobserved = torch.where(f.observed, 0.0, ls.unobserved + 1.0)
        return LoopState(q=q_next, qd=qd_new, q_prev=ls.q, q_prior=f.q_pred, feet=f.feet, gain_state=gain_state,
                         t=ls.t + 1, obs_lp=obs_lp, contacts=rho, last_obs_diff=obs_diff, last_innovation=innovation,
                         subject=ls.subject, unobserved=unobserved,
                         obs_feet=f.obs_feet if f.obs_feet is not None else ls.obs_feet,
                         prev_keypoints=f.keypoints if ls.prev_keypoints is not None else None)

    @staticmethod
    def _outputs(f: Frame, q_next, qdd, net, k_diag) -> dict:
        return {"q_pred": f.q_pred, "q": q_next, "qdd": qdd, "contact_logit": net["contact_logit"], "k_diag": k_diag}

    # ---------------------------------------------------------------------------------------
    def _root_relative_keypoints(self, q: torch.Tensor, subject: torch.Tensor | None) -> torch.Tensor:
        """(B, 67) -> the keypoints (B, 26, 3) relative to the root keypoint (on the loop's skeleton)."""
        p = self.fk(q, subject=subject)
        return p - p[..., :1, :]

    def frames(self, obs: torch.Tensor, subject: torch.Tensor | None = None, truncated: bool = False,
               preprocessed: bool = False):
        """A controller that owns its loop (``dynamics=quamo``), frame by frame: yields (t, the controller's
        state) for t = 0 .. T-1 of obs (B, T, 67). ``truncated``: the state is cut from the graph before every
        step, so a loss on frame t backpropagates through that step only (QuaMo's warm-up epochs)."""
        if not preprocessed:
            obs = self.filter.preprocess(self.sized_observation(obs, subject))
        s = self.init_loop(obs[:, 0], subject)
        yield 0, s
        for t in range(1, obs.shape[1]):
            s, _ = self.step(s.detached() if truncated else s, obs[:, t])
            yield t, s

    def controller_keypoints(self, root: torch.Tensor, rotations: torch.Tensor,
                             subject: torch.Tensor | None = None) -> torch.Tensor:
        """Keypoints (B, ..., 26, 3) of a controller's root positions (B, ..., 3) and quaternions (B, ..., 21, 4)
        straight from the rotations (no Euler angles: their gradient is singular at gimbal lock), on the
        sequences' skeletons ``subject`` (per ``model.skeleton``)."""
        bones = self.subject_bones(subject)
        return self.fk.from_rotations(root, state.quat_to_matrix(rotations), None if bones is None else bones.to(root))

    def rollout(self, obs: torch.Tensor, valid: torch.Tensor | None = None,
                subject: torch.Tensor | None = None, on_frame=None) -> dict[str, torch.Tensor]:
        """Run a whole batch of windows. obs (B, T, 67), valid (B, T) (1 = observed; None = all), subject
        (B, 26) the sequences' bone log scales (None = the average proxy) -> dict of
        (B, T, ...) tensors: q (output poses), and with dynamics q_pred, qdd (B, T, 66), contact_logit
        (B, T, 2), k_diag; a controller that owns its loop, keypoints (B, T, 26, 3). Missing frames hold the
        last observed value in ``obs`` (the data schema's rule), which is what the rows without fusion output
        or track there. ``on_frame``: called after each step of the loop (a progress bar's ``update``)."""
        obs = self.filter.preprocess(self.sized_observation(obs, subject))
        if self.dynamics.drives_loop:  # its poses, and their keypoints from the rotations
            states = []
            for _, s in self.frames(obs, subject, preprocessed=True):
                states.append(s)
                if on_frame is not None and len(states) > 1:
                    on_frame()
            root, rot = torch.stack([s.m for s in states], 1), torch.stack([s.rot for s in states], 1)
            return {"q": self.dynamics.pose(root, rot), "keypoints": self.controller_keypoints(root, rot, subject)}
        if not self.dynamics.simulates:
            return {"q": obs}
        if valid is None:
            valid = torch.ones(obs.shape[:2], dtype=obs.dtype, device=obs.device)
        valid = valid.to(obs)
        obs = self.to_loop(obs)  # the whole window at once (the loop's outputs go back at the end)
        ls = self._start(obs[:, 0], self._subject(subject, obs), obs[:, 1] if obs.shape[1] > 1 else None)
        q0 = ls.q[:, None]
        outs = []
        for t in range(obs.shape[1] - 1):
            ls, o = self._loop_step(ls, obs[:, t + 1], valid[:, t + 1])
            outs.append(o)
            if on_frame is not None:
                on_frame()
        res = {}
        for key, first in outs[0].items():
            if first is None:
                continue
            seq = torch.stack([o[key] for o in outs], 1)
            head = q0 if key in ("q", "q_pred") else seq[:, :1]  # frame 0 has no step: repeat step 1's
            res[key] = torch.cat([head, seq], 1)
            if key in ("q", "q_pred"):
                res[key] = self.from_loop(res[key])
        return res
