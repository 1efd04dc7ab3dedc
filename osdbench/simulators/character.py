"""The proxy character as a Pinocchio model, built in code, with URDF export.

Free-flyer root + 20 ball joints, each three revolute joints Z, X, Y (names ``<joint>_z/_x/_y``), so
Pinocchio's velocity order equals ours (``osdbench.core.state``). One frame per keypoint (``kp_<name>``).

    >>> char = Character()                # Human3.6M average, 69.89 kg
    >>> char.model.nq, char.model.nv       # (67, 66)
    >>> char.export_urdf("proxy.urdf")
    >>> Character(urdf="OSDCap/common/smpl_human.urdf")   # the authors' body (69.55 kg), from the user's clone

With ``urdf`` (``character.urdf=PATH``) the bodies' masses, centres, inertias and the joints' placements are
read from a URDF of the same structure (20 ball joints, each three revolute joints z, x, y, in our joint order)
written in the authors' body frame (x left, y up, z forward), turned into ours (``core.authors_frame``); the
keypoint frames stay our skeleton's.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from osdbench.core.authors_frame import AUTHORS_TO_OURS
from osdbench.core.skeleton import (
    JOINT_KEYPOINT,
    JOINT_NAMES,
    KEYPOINT_JOINT,
    KEYPOINT_NAMES,
    KEYPOINT_PARENTS,
    N_KEYPOINTS,
    Segment,
    Skeleton,
)

_AXES = (("z", pin.JointModelRZ, "0 0 1"), ("x", pin.JointModelRX, "1 0 0"), ("y", pin.JointModelRY, "0 1 0"))


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """Rotation taking +z onto ``direction`` (for cylinders, whose axis is z in Pinocchio and URDF)."""
    d = direction / np.linalg.norm(direction)
    return pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), d).matrix()


def segment_shape_placement(seg: Segment) -> pin.SE3:
    """Placement of the segment's shape (and inertia) in its joint frame."""
    center = np.asarray(seg.center, dtype=float)
    rot = _rotation_z_to(center) if seg.shape == "cylinder" else np.eye(3)
    return pin.SE3(rot, center)


INERTIA_CONVENTIONS = ("authors", "shapes")
#: the body frame the model is built in (``character.frame``): ours (x right, y forward, z up) or the authors'
#: (x left, y up, z forward; ``core.authors_frame``): its Z-X-Y chains then turn about their axes
FRAMES = ("ours", "authors")

#: the authors' URDF: each revolute link of a Z-X-Y chain (and every segment) carries this rotational inertia
AUTHORS_LINK_INERTIA = 0.1   # kg m^2, diag(0.1, 0.1, 0.1)
AUTHORS_LINK_MASS = 1e-5     # kg, each revolute link


def authors_link_inertia() -> pin.Inertia:
    """One revolute link of the authors' URDF: 1e-5 kg at the joint, diag(0.1) kg m^2."""
    return pin.Inertia(AUTHORS_LINK_MASS, np.zeros(3), AUTHORS_LINK_INERTIA * np.eye(3))


def segment_inertia(seg: Segment, convention: str = "shapes") -> pin.Inertia:
    """Spatial inertia of a segment about its joint frame.

    ``shapes``: derived from the segment's shape (box, cylinder, sphere) and mass; ``authors``: the
    authors' URDF convention, the mass at the segment's centre with diag(0.1) kg m^2 about it.
    """
    if convention == "authors":
        return pin.Inertia(seg.mass, np.asarray(seg.center, dtype=float), AUTHORS_LINK_INERTIA * np.eye(3))
    if convention != "shapes":
        raise ValueError(f"character.inertia must be one of {', '.join(INERTIA_CONVENTIONS)}, got {convention!r}")
    if seg.shape == "box":
        local = pin.Inertia.FromBox(seg.mass, *seg.size)
    elif seg.shape == "cylinder":
        local = pin.Inertia.FromCylinder(seg.mass, seg.size[0], seg.size[1])
    elif seg.shape == "sphere":
        local = pin.Inertia.FromSphere(seg.mass, seg.size[0])
    else:
        raise ValueError(f"segment {seg.name}: unknown shape {seg.shape!r} (box, cylinder, sphere)")
    return segment_shape_placement(seg).act(local)


class Character:
    """Pinocchio model (and one reusable ``data``) of the proxy character for a given skeleton.

    ``inertia``: ``authors`` (default; the authors' URDF: every revolute link 1e-5 kg with diag(0.1)
    kg m^2, every segment its mass at its centre with diag(0.1) kg m^2 -- the convention their torque
    dynamics relies on: no distal body has a tiny inertia) or ``shapes`` (inertias of the segments'
    boxes, cylinders and spheres; toes and hands ~1e-4 kg m^2).
    """

    def __init__(self, skeleton: Skeleton | None = None, inertia: str = "authors", urdf: str | Path | None = None,
                 frame: str = "ours"):
        if inertia not in INERTIA_CONVENTIONS:
            raise ValueError(f"character.inertia must be one of {', '.join(INERTIA_CONVENTIONS)}, got {inertia!r}")
        if frame not in FRAMES:
            raise ValueError(f"character.frame must be one of {', '.join(FRAMES)}, got {frame!r}")
        self.inertia = inertia
        self.frame = frame
        #: our frame -> the model's (row vectors: v_model = v_ours @ this): I, or A (= (A^T)^T) for the authors'
        self._to_model = np.eye(3) if frame == "ours" else np.array(AUTHORS_TO_OURS)
        self.skeleton = skeleton or Skeleton()
        self.urdf_path = None if urdf is None else Path(urdf)
        self.model = self._build_model() if urdf is None else self._model_from_urdf(self.urdf_path)
        self.data = self.model.createData()
        self.keypoint_frame_ids = [self.model.getFrameId(f"kp_{n}") for n in KEYPOINT_NAMES]

    @property
    def total_mass(self) -> float:
        return float(pin.computeTotalMass(self.model))

    def _model_offsets(self) -> np.ndarray:
        """The skeleton's offsets (26, 3) in the model's frame."""
        return self.skeleton.offsets @ self._to_model

    def _model_inertia(self, inertia: pin.Inertia) -> pin.Inertia:
        """A body inertia given in our frame, in the model's."""
        r = self._to_model.T  # v_model = r v_ours
        return pin.Inertia(inertia.mass, r @ inertia.lever, r @ inertia.inertia @ r.T)

    def _build_model(self) -> pin.Model:
        sk = self.skeleton
        offsets = self._model_offsets()
        model = pin.Model()
        model.name = "osdbench_proxy"
        root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
        # the last (Y) revolute joint of each body joint; index -1 is the root
        last = {-1: root}
        for j, name in enumerate(JOINT_NAMES):
            kp = JOINT_KEYPOINT[j]
            parent_joint = last[KEYPOINT_JOINT[KEYPOINT_PARENTS[kp]]]
            links = [authors_link_inertia()] * 3 if self.inertia == "authors" else [None] * 3
            last[j] = _add_chain(model, parent_joint, name, offsets[kp], links)
        for seg in sk.segments:
            model.appendBodyToJoint(last[seg.joint], self._model_inertia(segment_inertia(seg, self.inertia)),
                                    pin.SE3.Identity())
        _add_keypoint_frames(model, last, offsets)
        return model

    def _model_from_urdf(self, path: Path) -> pin.Model:
        """Our tree (free-flyer root, Z-X-Y chains, keypoint frames) with the URDF's placements and bodies turned
        into our frame. A revolute link before the last of its chain must carry an inertia that no rotation
        changes (its centre at the joint, isotropic): the two chains turn about different axes in between."""
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such URDF file (character.urdf); give the URDF in your own clone")
        src = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        n_rev = src.njoints - 2
        if n_rev != 3 * len(JOINT_NAMES):
            raise ValueError(f"{path}: {n_rev} revolute joints, expected {3 * len(JOINT_NAMES)} (20 ball joints as "
                             "z, x, y revolute chains); fix: character.urdf=null for the proxy")
        rot = np.array(AUTHORS_TO_OURS) if self.frame == "ours" else np.eye(3)  # the URDF's frame -> the model's

        def ours(inertia: pin.Inertia) -> pin.Inertia:
            return pin.Inertia(inertia.mass, rot @ inertia.lever, rot @ inertia.inertia @ rot.T)

        for k in range(2, src.njoints):
            axis = ("z", "x", "y")[(k - 2) % 3]
            if not src.joints[k].shortname().endswith("R" + axis.upper()):
                raise ValueError(f"{path}: joint {src.names[k]!r} is {src.joints[k].shortname()}, expected a "
                                 f"revolute joint about {axis} (each ball joint z, x, y, in order)")
            body = src.inertias[k]
            # (the authors' collar links: 1e-5 kg 5 cm off the joint, a first moment of 5e-7 kg m: negligible)
            if axis != "y" and (body.mass * np.linalg.norm(body.lever) > 1e-6
                                or np.abs(body.inertia - body.inertia[0, 0] * np.eye(3)).max() > 1e-9):
                raise ValueError(f"{path}: link of {src.names[k]!r} has its centre off the joint or an "
                                 "anisotropic inertia; only the last link of a chain may")
        chains = self._urdf_chains(src, rot, path)
        model = pin.Model()
        model.name = f"urdf:{path.name}"
        root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
        model.appendBodyToJoint(root, ours(src.inertias[1]), pin.SE3.Identity())
        last = {-1: root}
        for j, name in enumerate(JOINT_NAMES):
            kp = JOINT_KEYPOINT[j]
            parent_joint = last[KEYPOINT_JOINT[KEYPOINT_PARENTS[kp]]]
            first = chains[j]
            last[j] = _add_chain(model, parent_joint, name, rot @ src.jointPlacements[first].translation,
                                 [ours(src.inertias[first + i]) for i in range(3)])
        _add_keypoint_frames(model, last, self._model_offsets())
        return model

    def _urdf_chains(self, src: pin.Model, rot: np.ndarray, path: Path) -> list[int]:
        """For each of our joints (``JOINT_NAMES`` order), the index of its z joint in the URDF's model: the chain
        under the chain matched to its parent joint whose origin and first child's origin, turned into our frame,
        are nearest its own (a URDF's joint order is its parser's, not ours)."""
        starts = [k for k in range(2, src.njoints) if (k - 2) % 3 == 0]
        chain_of_last = {k + 2: k for k in starts}  # a chain's y joint -> its z joint
        parent_chain = {k: (-1 if src.parents[k] == 1 else chain_of_last.get(src.parents[k])) for k in starts}
        offsets = self._model_offsets()
        # a chain's place and its first child chain's (collars and the neck may start at one point)
        children = {k: [c for c in starts if parent_chain[c] == k] for k in starts}
        n = len(JOINT_NAMES)
        our_children = {j: [c for c in range(n) if KEYPOINT_JOINT[KEYPOINT_PARENTS[JOINT_KEYPOINT[c]]] == j]
                        for j in range(n)}

        def signature(k):
            first = rot @ src.jointPlacements[k].translation
            child = rot @ src.jointPlacements[children[k][0]].translation if children[k] else np.zeros(3)
            return np.concatenate([first, child])

        def our_signature(j):
            child = offsets[JOINT_KEYPOINT[our_children[j][0]]] if our_children[j] else np.zeros(3)
            return np.concatenate([offsets[JOINT_KEYPOINT[j]], child])

        matched, taken = {-1: -1}, set()
        for j, name in enumerate(JOINT_NAMES):
            kp = JOINT_KEYPOINT[j]
            under = matched[KEYPOINT_JOINT[KEYPOINT_PARENTS[kp]]]
            candidates = [k for k in starts if parent_chain[k] == under and k not in taken]
            if not candidates:
                raise ValueError(f"{path}: no ball joint left for our {name!r}: the URDF's tree is not the "
                                 "authors' (20 ball joints: legs, spine, collars, arms, neck, head)")
            dist = [np.linalg.norm(signature(k) - our_signature(j)) for k in candidates]
            best = candidates[int(np.argmin(dist))]
            if min(dist) > 0.05:
                raise ValueError(f"{path}: the joint nearest our {name!r} ({src.names[best]!r}) is "
                                 f"{min(dist) * 100:.0f} cm from its place: not the authors' proxy")
            matched[j] = best
            taken.add(best)
        return [matched[j] for j in range(len(JOINT_NAMES))]

    # ------------------------------------------------------------------------------------
    def urdf(self) -> str:
        """URDF text of the character (root link ``pelvis``; load with a free-flyer root joint)."""
        sk = self.skeleton
        offsets = sk.offsets
        segs = {s.joint: s for s in sk.segments}
        lines = ['<?xml version="1.0"?>', '<robot name="osdbench_proxy">']

        def inertial(inertia: pin.Inertia):
            c = inertia.lever
            ic = inertia.inertia  # about the centre of mass, in the link frame
            lines.append("    <inertial>")
            lines.append(f'      <origin xyz="{c[0]:.12g} {c[1]:.12g} {c[2]:.12g}" rpy="0 0 0"/>')
            lines.append(f'      <mass value="{inertia.mass:.12g}"/>')
            lines.append(
                f'      <inertia ixx="{ic[0, 0]:.12g}" ixy="{ic[0, 1]:.12g}" ixz="{ic[0, 2]:.12g}" '
                f'iyy="{ic[1, 1]:.12g}" iyz="{ic[1, 2]:.12g}" izz="{ic[2, 2]:.12g}"/>'
            )
            lines.append("    </inertial>")

        def link(name: str, seg: Segment | None, revolute: bool = False):
            lines.append(f"  <link name={quoteattr(name)}>")
            body = authors_link_inertia() if (revolute and self.inertia == "authors") else None
            if seg is not None:
                s = segment_inertia(seg, self.inertia)
                body = s if body is None else body + s
            if body is not None:
                inertial(body)
            if seg is not None:
                place = segment_shape_placement(seg)
                rpy = pin.rpy.matrixToRpy(place.rotation)
                t = place.translation
                geo = {
                    "box": lambda s: f'<box size="{s[0]:.6g} {s[1]:.6g} {s[2]:.6g}"/>',
                    "cylinder": lambda s: f'<cylinder radius="{s[0]:.6g}" length="{s[1]:.6g}"/>',
                    "sphere": lambda s: f'<sphere radius="{s[0]:.6g}"/>',
                }[seg.shape](seg.size)
                lines.append("    <visual>")
                lines.append(f'      <origin xyz="{t[0]:.9g} {t[1]:.9g} {t[2]:.9g}" '
                             f'rpy="{rpy[0]:.9g} {rpy[1]:.9g} {rpy[2]:.9g}"/>')
                lines.append(f"      <geometry>{geo}</geometry>")
                lines.append("    </visual>")
            lines.append("  </link>")

        def joint(name: str, jtype: str, parent: str, child: str, xyz, axis: str | None):
            lines.append(f"  <joint name={quoteattr(name)} type={quoteattr(jtype)}>")
            lines.append(f"    <parent link={quoteattr(parent)}/>")
            lines.append(f"    <child link={quoteattr(child)}/>")
            lines.append(f'    <origin xyz="{xyz[0]:.9g} {xyz[1]:.9g} {xyz[2]:.9g}" rpy="0 0 0"/>')
            if axis:
                lines.append(f'    <axis xyz="{axis}"/>')
                lines.append('    <limit lower="-6.2832" upper="6.2832" effort="1000" velocity="100"/>')
            lines.append("  </joint>")

        link("pelvis", segs[-1])
        body_link = {-1: "pelvis"}
        for j, name in enumerate(JOINT_NAMES):
            kp = JOINT_KEYPOINT[j]
            parent = body_link[KEYPOINT_JOINT[KEYPOINT_PARENTS[kp]]]
            xyz = offsets[kp]
            for suffix, _, axis in _AXES:
                child = name if suffix == "y" else f"{name}_{suffix}_link"
                link(child, segs.get(j) if suffix == "y" else None, revolute=True)
                joint(f"{name}_{suffix}", "revolute", parent, child, xyz, axis)
                parent, xyz = child, (0.0, 0.0, 0.0)
            body_link[j] = name
        for k in range(N_KEYPOINTS):
            if KEYPOINT_JOINT[k] < 0 and k != 0:
                parent = body_link[KEYPOINT_JOINT[KEYPOINT_PARENTS[k]]]
                link(f"{KEYPOINT_NAMES[k]}_site", None)
                joint(f"{KEYPOINT_NAMES[k]}_fixed", "fixed", parent, f"{KEYPOINT_NAMES[k]}_site", offsets[k], None)
        lines.append("</robot>")
        return "\n".join(lines) + "\n"

    def export_urdf(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.urdf())
        return path


def _add_chain(model: pin.Model, parent: int, name: str, origin: np.ndarray, bodies: list) -> int:
    """One ball joint as revolute joints Z, X, Y at ``origin`` in ``parent``'s frame, each carrying its body of
    ``bodies`` (a ``pin.Inertia`` or None); returns the last (Y) joint."""
    placement = pin.SE3(np.eye(3), np.asarray(origin, dtype=float))
    for (suffix, jtype, _), body in zip(_AXES, bodies):
        parent = model.addJoint(parent, jtype(), placement, f"{name}_{suffix}")
        if body is not None:
            model.appendBodyToJoint(parent, body, pin.SE3.Identity())
        placement = pin.SE3.Identity()
    return parent


def _add_keypoint_frames(model: pin.Model, last: dict, offsets: np.ndarray) -> None:
    """A frame ``kp_<name>`` per keypoint: at its joint's origin (or the root), or an end site at its offset from
    the parent keypoint's joint; ``last``: our joint index (-1 the root) -> its last Pinocchio joint."""
    for k, name in enumerate(KEYPOINT_NAMES):
        j = KEYPOINT_JOINT[k]
        if j >= 0 or k == 0:
            parent, placement = last[j], pin.SE3.Identity()
        else:
            parent = last[KEYPOINT_JOINT[KEYPOINT_PARENTS[k]]]
            placement = pin.SE3(np.eye(3), offsets[k])
        model.addFrame(pin.Frame(f"kp_{name}", parent, placement, pin.FrameType.OP_FRAME))


def load_urdf(path: str | Path) -> pin.Model:
    """Load a URDF (e.g. one written by ``Character.export_urdf``) with a free-flyer root."""
    return pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
