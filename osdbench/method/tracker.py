"""Frame-by-frame use of a trained row: ``pose = tracker.step(observation)``, the loop state carried between
calls (the same step as training and evaluation, so online results equal the offline rollout's)."""

from __future__ import annotations

from dataclasses import replace

import torch

from osdbench.core import state
from osdbench.core.skeleton import N_KEYPOINTS
from osdbench.method.system import ConfigurationError, OSDSystem

#: bone log scales per skeleton: one per keypoint (its bone from the parent)
N_BONES = N_KEYPOINTS


class OnlineTracker:
    """Frame-by-frame API: ``pose = tracker.step(observation)`` with the state carried between calls.

    observation: (67,) or (B, 67), a torch tensor or numpy array (converted to the system's dtype);
    returns the output pose of that frame, same shape. Offline filters (median, Gaussian) are refused:
    they need the whole sequence.

    Every frame is checked against ``plausibility`` (:class:`osdbench.core.state.Plausibility`; default:
    the ``plausibility`` section of ``configs/config.yaml``): a row with a NaN/inf value, a root far from
    the origin (100 m), a joint angle beyond two turns or a root quaternion far from unit length is a
    **missing observation**: the last valid observation is held (a neutral pose at the origin before any),
    the Kalman update is skipped (the physics prediction goes on), and ``tracker.valid`` (B,) says which
    rows of the last frame were observed (``step(..., return_valid=True)`` returns it too). A bad frame is
    never propagated into the state.

    ``subject``: the person's skeleton as bone log scales (26,) or (B, 26) of the proxy's average bones (an IK
    fit's ``bone_log_scale``), used with ``model.skeleton=subject``; None = the average proxy.
    """

    def __init__(self, system: OSDSystem, plausibility: state.Plausibility | None = None,
                 subject=None):
        if not system.online:
            raise ConfigurationError(f"filter={system.filter.name} is offline (whole-sequence smoothing); "
                                     "OnlineTracker needs an online filter")
        if plausibility is None:
            from osdbench.plumbing.config import root_section

            plausibility = state.Plausibility.from_config(root_section("plausibility"))
        self.plausibility = plausibility
        self.system = system.eval()
        self._dtype = next((p.dtype for p in system.parameters()), torch.float32)
        self.reset(subject)

    @classmethod
    def from_pretrained(cls, model: str = "default", subject=None) -> "OnlineTracker":
        """A tracker of a shipped model (``default``: ``docs/models.md``) or a model folder, with that model's
        ``plausibility`` ranges; no training, no run folder. Weights that do not fit this code are one
        :class:`osdbench.method.pretrained.PretrainedError` line naming both versions."""
        from osdbench.method.pretrained import load_pretrained

        loaded = load_pretrained(model)
        ranges = loaded.config.get("plausibility")
        plausibility = state.Plausibility.from_config(ranges) if ranges is not None else None
        return cls(loaded.system, plausibility, subject)

    def reset(self, subject=None):
        """Forget the sequence: the next frame starts new sequences (any batch size), of the person whose bone
        log scales are ``subject`` (26,) or (B, 26) (None = the average proxy)."""
        self.subject = None if subject is None else self._bones(subject)
        self.ls = None
        self._y0: torch.Tensor | None = None  # the first (filtered) observation: a starting velocity may read it
        self._obs_state = None
        self._t = -1
        self._held: torch.Tensor | None = None
        self.valid: torch.Tensor | None = None

    def _bones(self, subject) -> torch.Tensor:
        """``subject`` as (B, 26) bone log scales; one line naming the shape expected otherwise."""
        try:
            bones = torch.as_tensor(subject, dtype=self._dtype)
        except (TypeError, ValueError, RuntimeError) as e:
            raise ValueError(f"subject: expected bone log scales (26,) or (B, 26) of numbers ({e})") from None
        if bones.dim() not in (1, 2) or bones.shape[-1] != N_BONES:
            raise ValueError(f"subject: expected bone log scales of shape ({N_BONES},) or (B, {N_BONES}) (an IK fit's "
                             f"bone_log_scale), got {tuple(bones.shape)}")
        if not torch.isfinite(bones).all():
            raise ValueError("subject: bone log scales hold NaN or inf")
        return bones.reshape(-1, N_BONES)

    def _checked(self, observation) -> tuple[torch.Tensor, torch.Tensor, bool]:
        """(B, 67) observation with bad rows replaced by the held one, (B,) validity, single-frame input."""
        try:
            obs = torch.as_tensor(observation)
        except (TypeError, ValueError, RuntimeError) as e:
            raise ValueError(f"observation: expected a (67,) or (B, 67) array of numbers ({e})") from None
        if not (obs.is_floating_point() or obs.dtype in (torch.int32, torch.int64)):
            raise ValueError(f"observation: expected numbers, got dtype {obs.dtype}")
        single = obs.dim() == 1
        obs = (obs[None] if single else obs).to(self._dtype)
        if obs.dim() != 2 or obs.shape[-1] != state.Q_DIM:
            raise ValueError(f"observation: expected shape ({state.Q_DIM},) or (B, {state.Q_DIM}) in the state layout "
                             f"of osdbench/core/state.py, got {tuple(torch.as_tensor(observation).shape)}")
        if self._held is not None and obs.shape[0] != self._held.shape[0]:
            raise ValueError(f"observation: batch size changed from {self._held.shape[0]} to {obs.shape[0]} "
                             "mid-sequence; call tracker.reset() to start new sequences")
        if self.subject is not None and self.subject.shape[0] not in (1, obs.shape[0]):
            raise ValueError(f"observation: batch size {obs.shape[0]}, but subject gives {self.subject.shape[0]} "
                             "skeletons; give one skeleton (26,) or one per sequence (B, 26)")
        ok = self.plausibility(obs)
        held = self._held if self._held is not None else state.identity_q(obs.shape[0], dtype=obs.dtype)
        # valid rows (all finite) pass unchanged (online results must equal the offline rollout's); bad rows
        # are held: ``where`` takes nothing from the unselected row, NaN included
        obs = torch.where(ok[:, None], obs, held)
        self._held = obs
        return obs, ok, single

    def step(self, observation, return_valid: bool = False):
        # inference mode skips autograd's view and version bookkeeping (~0.25 ms a frame at batch 1); a
        # compiled step runs under no_grad instead (dynamo's guards reject inference tensors' key set)
        with torch.no_grad() if self.system.compiled else torch.inference_mode():
            pose, ok = self._step(observation)
        # the caller's copy, made outside inference mode: a normal tensor it may edit in place (or through
        # .numpy()) without that ever reaching the loop state
        pose = pose.clone()
        return (pose, ok.clone()) if return_valid else pose

    def _step(self, observation) -> tuple[torch.Tensor, torch.Tensor]:
        obs, ok, single = self._checked(observation)
        self.valid = ok
        sysm, filt = self.system, self.system.filter
        subject = None if self.subject is None else self.subject.expand(obs.shape[0], -1)
        obs = sysm.sized_observation(obs, subject)
        self._t += 1
        if self._t == 0:
            self._obs_state = filt.init_observation_state(obs)
            y = obs
        else:
            y, self._obs_state = filt.step_observation(obs, self._obs_state, self._t)
        if not sysm.has_loop:
            pose = y
        elif self.ls is None:
            self.ls = sysm.init_loop(y, subject)
            self._y0 = y
            pose = sysm.loop_pose(self.ls)
        else:
            # the starting velocity reads frame 1 (as rollout); a controller that owns its loop starts its own
            if self._t == 1 and not sysm.dynamics.drives_loop and sysm.start.needs_second_frame:
                self.ls = replace(self.ls, qd=sysm.start_velocity(self.ls, self._y0, y))
            self.ls, out = sysm.step(self.ls, y, ok.to(y))
            pose = out["q"]
        return (pose[0], ok[0]) if single else (pose, ok)
