"""Kinematic models of the two Shadow hands and the piano keys, for the IK specialist.

Why a model of our own: the controller must label *any* state (the DAgger labeller sees only observations), so it
cannot read the env's live physics. It compiles each hand's own MJCF (``hand.mjcf_model`` of robopianist's
``ShadowHand`` entity: the same joints, limits, actuators and attachment pose as in the env, 23 dofs instead of
the scene's 134) and reads the key geometry once from the compiled scene at rest. The joint positions in the
observation then fully determine each hand's forward kinematics; a per-hand offset between the observed and the
modelled fingertips absorbs any base shift (``randomize_hand_positions``).

The action of a hand is its actuators' position targets: a joint actuator targets its joint, a tendon actuator
(``A_FFJ0`` and friends) targets the tendon length ``J1 + J2``; :attr:`HandModel.actuation` maps joint targets to
actuator targets, so the coupling is handled once, from the model's own tendon definition.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pianoverse.fingering import ot

N_KEYS = 88


@dataclass
class HandModel:
    """One hand: a standalone MjModel plus the maps between observation, model and action."""

    model: mujoco.MjModel
    obs_to_qpos: np.ndarray  # (23,) qpos address of each joint in the observation's joint order
    tip_sites: np.ndarray  # (5,) site ids, thumb .. little
    tip_site_names: tuple[str, ...]
    actuation: np.ndarray  # (19, nq) actuator target = actuation @ qpos
    ctrl_low: np.ndarray  # (19,) actuator control range (the env's action spec for this hand)
    ctrl_high: np.ndarray
    coupled: tuple[tuple[int, int], ...]  # (J1, J2) qpos addresses of each tendon-driven finger
    slide_qpos: tuple[int, int]  # forearm_tx, forearm_ty qpos addresses

    def joints_from_obs(self, joints: np.ndarray) -> np.ndarray:
        """Model qpos from the observation's 23 joint positions, clipped into the joint limits."""
        q = np.zeros(self.model.nq)
        q[self.obs_to_qpos] = joints
        lo, hi = self.model.jnt_range[:, 0], self.model.jnt_range[:, 1]
        limited = self.model.jnt_limited.astype(bool)
        qa = self.model.jnt_qposadr
        q[qa[limited]] = np.clip(q[qa[limited]], lo[limited], hi[limited])
        return q

    def normalised_action(self, qpos: np.ndarray) -> np.ndarray:
        """Actuator targets for joint targets ``qpos``, in the env's [-1, 1] action units (clipped)."""
        target = self.actuation @ qpos
        a = 2.0 * (target - self.ctrl_low) / (self.ctrl_high - self.ctrl_low) - 1.0
        return np.clip(a, -1.0, 1.0)


def hand_model(hand) -> HandModel:
    """Compile ``hand`` (a robopianist ``ShadowHand`` entity) alone and build its maps."""
    from dm_control import mjcf

    physics = mjcf.Physics.from_mjcf_model(hand.mjcf_model)
    model = physics.model.ptr
    model = _copy(model)
    names = [j.name for j in hand.joints]
    obs_to_qpos = np.array(
        [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in names]
    )
    sites = tuple(s.name for s in hand.fingertip_sites)
    tip_sites = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in sites])
    actuation = np.zeros((model.nu, model.nq))
    coupled: list[tuple[int, int]] = []
    for i in range(model.nu):
        kind, obj = model.actuator_trntype[i], model.actuator_trnid[i, 0]
        if kind == mujoco.mjtTrn.mjTRN_JOINT:
            actuation[i, model.jnt_qposadr[obj]] = 1.0
        elif kind == mujoco.mjtTrn.mjTRN_TENDON:
            adr, num = model.tendon_adr[obj], model.tendon_num[obj]
            pair = []
            for w in range(adr, adr + num):
                if model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_JOINT:
                    raise ValueError(f"{hand.name}: tendon actuator {i} is not a fixed joint tendon")
                qadr = model.jnt_qposadr[model.wrap_objid[w]]
                actuation[i, qadr] += model.wrap_prm[w]
                pair.append(int(qadr))
            if len(pair) == 2:
                coupled.append((pair[0], pair[1]))
        else:
            raise ValueError(f"{hand.name}: actuator {i} has an unsupported transmission")
    slides = tuple(
        int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])
        for n in ("forearm_tx", "forearm_ty")
    )
    return HandModel(
        model=model,
        obs_to_qpos=obs_to_qpos,
        tip_sites=tip_sites,
        tip_site_names=sites,
        actuation=actuation,
        ctrl_low=np.array(model.actuator_ctrlrange[:, 0]),
        ctrl_high=np.array(model.actuator_ctrlrange[:, 1]),
        coupled=tuple(coupled),
        slide_qpos=(slides[0], slides[1]),
    )


def _copy(model: mujoco.MjModel) -> mujoco.MjModel:
    """An MjModel that does not share memory with a dm_control physics (which may be freed)."""
    import copy

    return copy.deepcopy(model)


@dataclass(frozen=True)
class KeyGeometry:
    """The 88 keys at rest, in world coordinates (m)."""

    centre: np.ndarray  # (88, 3) key geom centres
    half_size: np.ndarray  # (88, 3) key geom half sizes (x: along the key, y: across, z: height)
    is_black: np.ndarray  # (88,) bool
    max_angle: np.ndarray  # (88,) rad, the key joint's upper limit (fully pressed)
    hinge_x: np.ndarray  # (88,) x of the key joint axis (the back of the key)

    @property
    def top(self) -> np.ndarray:
        """(88,) z of the key tops."""
        return self.centre[:, 2] + self.half_size[:, 2]

    def ot_targets(self) -> np.ndarray:
        """The OT reward's target points (``pianoverse.fingering.key_target_points``)."""
        return ot.key_target_points(self.centre, self.half_size)


def key_geometry(physics, piano) -> KeyGeometry:
    """Read the key geoms and joints of ``piano`` (robopianist ``Piano``) from a scene ``physics`` at rest."""
    geoms = [key.geom[0] for key in piano.keys]
    geom_ids = np.asarray(physics.bind(geoms).element_id)
    joints = list(piano.joints)
    jids = np.asarray(physics.bind(joints).element_id)
    m = physics.model
    data = mujoco.MjData(m.ptr)
    mujoco.mj_kinematics(m.ptr, data)
    centre = np.array(data.geom_xpos[geom_ids])
    half = np.array(m.geom_size[geom_ids])
    hinge_x = np.array(data.xanchor[jids, 0]) if hasattr(data, "xanchor") else centre[:, 0] - half[:, 0]
    return KeyGeometry(
        centre=centre,
        half_size=half,
        is_black=half[:, 1] < 0.008,
        max_angle=np.array(m.jnt_range[jids, 1]),
        hinge_x=hinge_x,
    )
