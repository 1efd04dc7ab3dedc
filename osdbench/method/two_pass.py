"""Refining a whole recording offline with a causal row: the loop run forward, and again over the recording
reversed in time, the two estimates met halfway at every frame (a two-filter smoother with equal weights).

A causal filter lags its input; run backward it leads by as much, so their midpoint cancels the lag to first
order and averages two estimates of each frame's noise (``docs/models.md`` measures both on held-out
estimators). The physics is time-symmetric where it matters here: a body tracking a target under gravity and
ground contact is the same problem with the target played backward. Only for whole recordings
(``osdbench refine``); ``OnlineTracker`` sees one frame at a time and stays one-pass.
"""

from __future__ import annotations

import torch

from osdbench.core import state

#: what ``osdbench refine --passes`` accepts: 1 (forward only, the method as trained) or 2 (forward and backward)
PASSES = (1, 2)
#: refine's default (``docs/models.md``: lower error than one pass on every held-out estimator measured)
DEFAULT_PASSES = 2


def reversed_in_time(obs: torch.Tensor, valid: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """obs (B, T, 67), valid (B, T) or None -> both played backward, each missing frame holding the last frame
    observed *in the reversed order* (the data schema's rule), so the backward pass sees a well-formed input."""
    obs, valid = obs.flip(1), None if valid is None else valid.flip(1)
    if valid is None:
        return obs, None
    seen = valid > 0.5
    frame = torch.arange(obs.shape[1], device=obs.device).expand_as(seen)
    src = torch.cummax(torch.where(seen, frame, -1), dim=1).values  # the last observed frame so far, (B, T)
    src = torch.where(src < 0, seen.to(torch.int8).argmax(1, keepdim=True), src)  # before it: the first observed
    return torch.gather(obs, 1, src[..., None].expand_as(obs)), valid


def rollout(system, obs: torch.Tensor, valid: torch.Tensor | None = None, subject: torch.Tensor | None = None,
            passes: int = 2, on_frame=None) -> torch.Tensor:
    """The refined poses (B, T, 67) of ``system`` (an ``OSDSystem``) over obs (B, T, 67), valid (B, T),
    subject (B, 26): ``passes`` 1 is ``system.rollout``'s output; 2 that output met halfway with the backward
    pass (:func:`met_with_backward`). ``on_frame`` is called after every step of each pass (a progress bar over
    ``passes * (T - 1)`` frames)."""
    return rollout_with_contacts(system, obs, valid, subject, passes, on_frame)[0]


def rollout_with_contacts(system, obs: torch.Tensor, valid: torch.Tensor | None = None,
                          subject: torch.Tensor | None = None, passes: int = 2, on_frame=None
                          ) -> tuple[torch.Tensor, torch.Tensor | None]:
    """:func:`rollout`'s poses and the loop's contact probabilities (B, T, 2) (the mean of the two passes'
    at each frame; None for a row without a contact model)."""
    if passes not in PASSES:
        raise ValueError(f"passes must be one of {', '.join(map(str, PASSES))}, got {passes!r}")
    if passes == 1:
        out = system.rollout(obs, valid, subject, on_frame=on_frame)
        return out["q"], _probabilities(out)
    # both passes as one batch of 2B sequences (they are independent): one loop over T frames, not two (the
    # loop's per-step cost barely grows with the batch; refine's two passes took twice one pass's time)
    back_obs, back_valid = reversed_in_time(obs, valid)
    both_valid = None if valid is None else torch.cat([valid, back_valid])
    both_subject = None if subject is None else torch.cat([subject, subject])
    counted = None if on_frame is None else (lambda *a: (on_frame(*a), on_frame(*a)))  # a step of each pass
    out = system.rollout(torch.cat([obs, back_obs]), both_valid, both_subject, on_frame=counted)
    q = out["q"]
    forward, backward = q[: len(obs)], q[len(obs):].flip(1)
    rho = _probabilities(out)
    if rho is not None:
        rho = 0.5 * (rho[: len(obs)] + rho[len(obs):].flip(1))
    return state.midpoint(forward, backward), rho


def _probabilities(out: dict) -> torch.Tensor | None:
    return torch.sigmoid(out["contact_logit"]) if "contact_logit" in out else None


def met_with_backward(system, forward: torch.Tensor, obs: torch.Tensor, valid: torch.Tensor | None = None,
                      subject: torch.Tensor | None = None, on_frame=None) -> torch.Tensor:
    """The midpoint (:func:`state.midpoint`, (B, T, 67)) of ``forward`` (B, T, 67), the system's forward pass
    over obs, and its backward pass (:func:`reversed_in_time`) played forward again: for a caller that already
    has the forward pass (and what else it returned)."""
    backward = system.rollout(*reversed_in_time(obs, valid), subject, on_frame=on_frame)["q"].flip(1)
    return state.midpoint(forward, backward)
