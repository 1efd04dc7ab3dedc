"""What the networks read at each frame: OSDNet's state vector and the gain GRU's input.

Two forms of each, a config value (``model.state_input``, ``model.gain_input``):

``authors`` (the authors' ``main.py``; 349 values, as their ``in_dim``)::

    state vector = [keypoints of q_t (26 x 3, learned bones) | q_t (67) | qd_t (66) | observation (67) |
                    pose error observation - q_t (66, product form) | contacts of the last frame (2) |
                    centre of mass (3)]   (+ M(q_t) flattened, when ``model.feed_mass_matrix``)
    gain input   = [state vector | observation - q_t, innovation   (both of the *previous* frame, 67 each) |
                    evolution q_t - q_{t-1}, update q_t - q_{t|t-1}   (67 each)]

  Every difference in the product form of :func:`osdbench.core.state.product_difference`. The observation and
  innovation differences reach the GRU one frame late (the authors compute them after the network call and
  read them at the next frame); the current observation enters through the state vector. The authors start
  the contacts at the ground truth's first frame; here they start at 0 (no ground truth in the loop).

``compact`` (our first implementation; 200 / 401 values)::

    state vector = [q_t | qd_t | observation - q_t (raw)]         (+ M(q_t) flattened, as above)
    gain input   = [q_t | qd_t | evolution | update | innovation | observation - q_t]   (current frame, raw)

The contact and force heads read (``model.heads``): ``authors``, their 73 values (:func:`authors_contact_input`: the
11 leg keypoints of q_t, how far each moved over the last frame (L1), the 8 leg joints' angles, the last contacts,
the centre of mass); ``ours``, the 6 foot points' positions and velocities (36, :func:`feet_features`).

With ``model.gain_reads_sizes`` the gain input ends with the *sizes* of the two observation differences it reads,
``log(|d| + 1e-3)`` per value (66 each, w dropped; :func:`difference_sizes`): a noise level is a second moment,
which the differences' signed values reach only through the GRU's own nonlinearity. With ``model.gain_reads_gap``
it ends with ``log(1 + n)``, n the frames the loop has predicted since its last observation (:func:`gap_length`):
a classical Kalman filter's covariance grows over predict-only steps, so its gain after a gap is larger.

Shapes: B sequences; all functions pure.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from osdbench.core import state
from osdbench.core.skeleton import N_KEYPOINTS

FORMS = ("authors", "compact")
N_CONTACTS = 2
#: length of the gain input's four difference features
DIFFERENCES = 4 * state.Q_DIM
#: length of the difference sizes (``model.gain_reads_sizes``) and their floor (m / rad)
SIZES, SIZE_FLOOR = 2 * state.QD_DIM, 1e-3
#: length of the gap length (``model.gain_reads_gap``)
GAP = 1


def state_vector_dim(form: str) -> int:
    """Length of the state vector without the mass matrix."""
    if form == "authors":  # (the form is checked once, by the config schema: model.state_input)
        return N_KEYPOINTS * 3 + state.Q_DIM + state.QD_DIM + state.Q_DIM + state.QD_DIM + N_CONTACTS + 3
    return state.Q_DIM + state.QD_DIM + state.Q_DIM


def gain_input_dim(form: str, state_dim: int) -> int:
    """Length of the gain GRU's input without the mass matrix, for a state vector of ``state_dim``."""
    if form == "authors":  # (model.gain_input)
        return state_dim + DIFFERENCES
    return state.Q_DIM + state.QD_DIM + DIFFERENCES


def feet_features(feet: torch.Tensor, feet_prev: torch.Tensor, root: torch.Tensor, dt: float, frame: str,
                  unit: float | None) -> torch.Tensor:
    """What the contact and force heads read of the feet (``model.feet_frame``, ``model.feet_unit``): the 6
    foot points (B, 6, 3) and their motion from the last frame's ``feet_prev`` -> (B, 36). ``world``: the
    positions as they are (ours so far); ``root``: their horizontal position relative to the root's (``root``
    (B, 3); heights stay above the ground), so a contact looks the same wherever in the room it happens.
    ``unit`` None: positions in m and velocities in m/s (ours so far); a length u (m): positions and the
    per-frame displacements both in units of u, so that a foot a few u off the ground reads as a few, not as
    hundredths (a head the optimizer moves by ~lr a step can then turn a height into a contact decision)."""
    if frame == "root":
        feet, feet_prev = (p - F.pad(root[:, None, :2], (0, 1)) for p in (feet, feet_prev))
    if unit is None:
        return torch.cat([feet, (feet - feet_prev) / dt], -1).flatten(1)
    return torch.cat([feet, feet - feet_prev], -1).flatten(1) / unit


#: the authors' contact input: the first 11 keypoints (root and legs) and the first 8 joints (the legs)
LEG_KEYPOINTS = 11
LEG_JOINTS = 8
AUTHORS_CONTACT_INPUT = LEG_KEYPOINTS * 3 + LEG_KEYPOINTS + LEG_JOINTS * 3 + N_CONTACTS + 3  # 73


def authors_contact_input(keypoints: torch.Tensor, keypoints_prev: torch.Tensor, q: torch.Tensor,
                          contacts: torch.Tensor, com: torch.Tensor) -> torch.Tensor:
    """The authors' contact and force heads' input (B, 73) (``contact_input`` in their ``main.py``): keypoints of
    q_t (B, 26, 3) and of q_{t-1}, q_t (B, 67), the last contacts (B, 2), the centre of mass (B, 3)."""
    legs = keypoints[:, :LEG_KEYPOINTS]
    moved = (legs - keypoints_prev[:, :LEG_KEYPOINTS]).abs().sum(-1)
    angles = state.joint_angles(q)[:, :LEG_JOINTS].flatten(1)
    return torch.cat([legs.flatten(1), moved, angles, contacts, com], -1)


def gap_length(unobserved: torch.Tensor) -> torch.Tensor:
    """(B, 1) frames since the loop's last observation (0: the last frame was observed) -> (B, 1) ``log(1 + n)``."""
    return torch.log1p(unobserved)


def difference_sizes(obs_diff: torch.Tensor, innovation: torch.Tensor) -> torch.Tensor:
    """(B, 132): ``log(|d| + SIZE_FLOOR)`` of the observation difference and the innovation (B, 67 each), their
    quaternion w slot dropped (:func:`osdbench.core.state.without_w`)."""
    d = torch.cat([state.without_w(obs_diff), state.without_w(innovation)], -1)
    return torch.log(d.abs() + SIZE_FLOOR)


def product_differences(*pairs: tuple[torch.Tensor, torch.Tensor]) -> list[torch.Tensor]:
    """:func:`osdbench.core.state.product_difference` of several (to, from) pairs of (B, 67) in one batched call
    (one frame needs five: a step is hundreds of small ops, so fewer and larger ones are faster)."""
    d = state.product_difference(torch.stack([a for a, _ in pairs]), torch.stack([b for _, b in pairs]))
    return list(d.unbind(0))


def state_vector(form: str, q: torch.Tensor, qd: torch.Tensor, obs: torch.Tensor,
                 keypoints: torch.Tensor | None = None, contacts: torch.Tensor | None = None,
                 com: torch.Tensor | None = None, obs_difference: torch.Tensor | None = None) -> torch.Tensor:
    """(B, state_vector_dim) from q_t (B, 67), qd_t (B, 66), the observation of frame t+1 (B, 67) and, for
    the authors' form, keypoints of q_t (B, 26, 3), last contacts (B, 2), centre of mass (B, 3) and
    optionally ``product_difference(obs, q)`` (B, 67) when already computed."""
    if form == "authors":
        pose_error = state.product_error(obs, q) if obs_difference is None else state.without_w(obs_difference)
        return torch.cat([keypoints.flatten(1), q, qd, obs, pose_error, contacts, com], -1)
    return torch.cat([q, qd, obs - q], -1)


def observation_differences(form: str, obs: torch.Tensor, q: torch.Tensor, predicted_obs: torch.Tensor):
    """(observation - q_t, innovation observation - H q_{t+1|t}), each (B, 67), in the form's arithmetic."""
    if form == "authors":
        return state.product_difference(obs, q), state.product_difference(obs, predicted_obs)
    return obs - q, obs - predicted_obs


def gain_input(form: str, state_vec: torch.Tensor, q: torch.Tensor, qd: torch.Tensor, q_prev: torch.Tensor,
               q_prior: torch.Tensor, obs_diff: torch.Tensor, innovation: torch.Tensor,
               last_obs_diff: torch.Tensor | None = None, last_innovation: torch.Tensor | None = None,
               evolution: torch.Tensor | None = None, update: torch.Tensor | None = None) -> torch.Tensor:
    """(B, gain_input_dim) for the GRU. q_prev = q_{t-1|t-1}, q_prior = q_{t|t-1} (B, 67); obs_diff and
    innovation of this frame (B, 67); the authors' form reads last frame's (``last_*``) instead, and the
    product differences q - q_prev (``evolution``) and q - q_prior (``update``) when already computed."""
    if form == "authors":
        if evolution is None or update is None:
            evolution, update = product_differences((q, q_prev), (q, q_prior))
        return torch.cat([state_vec, last_obs_diff, last_innovation, evolution, update], -1)
    return torch.cat([q, qd, q - q_prev, q - q_prior, innovation, obs_diff], -1)
