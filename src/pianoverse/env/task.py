"""The RP1M piano task: robopianist's two-Shadow-hand task with OT fingering and RP1M's reward.

We subclass :class:`robopianist.suite.tasks.piano_with_shadow_hands.PianoWithShadowHands` (dm_control composer)
instead of forking the simulator. The PyPI robopianist 1.0.10 predates PR #24, so the OT fingering reward
lives here and in :mod:`pianoverse.fingering.ot`.

Reward [RP1M-paper Eq. 3, App. B.1], each term reported separately in :attr:`PianoverseTask.reward_terms`::

    r = r_OT + r_press + r_sustain + 0.5 * r_collision + 5e-3 * r_energy

* ``r_press`` and ``r_sustain`` are robopianist's own ``_compute_key_press_reward`` / ``_compute_sustain_reward``
  (``ot_weight`` and ``collision_weight`` scale their terms, 1 and 0.5 in RP1M's).
* ``r_collision = 1 - 1[forearm collision]`` (0 or 1), from the same contact test robopianist's forearm reward
  uses; robopianist's own forearm term already *is* ``0.5 * r_collision`` (it returns 0.5 or 0).
* ``r_energy = -sum |actuator force| * |actuator velocity|`` over both hands. Robopianist's
  ``_compute_energy_reward`` multiplies by ``-energy_penalty_coef`` itself (default 5e-3), so we build the parent
  with ``energy_penalty_coef=1`` to get the raw ``r_energy`` and apply the 5e-3 once, here: the weighted term
  equals robopianist's default energy reward exactly, with no double counting.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from dm_control import mjcf
from mujoco_utils import collision_utils
from robopianist.music import midi_file
from robopianist.music.constants import MIN_MIDI_PITCH_PIANO
from robopianist.suite import composite_reward
from robopianist.suite.tasks.piano_with_shadow_hands import PianoWithShadowHands

from pianoverse import metrics
from pianoverse.env.options import EnvOptions
from pianoverse.fingering import ot

REWARD_TERMS = ("ot", "press", "sustain", "collision", "energy")
# A key is down within 0.5 degrees of its joint's end stop [RP-code robopianist/models/piano/piano.py _KEY_THRESHOLD].
KEY_DOWN_MARGIN = 0.00872665


def trim_silence(midi: midi_file.MidiFile) -> midi_file.MidiFile:
    """The MIDI from its first onset to its *latest* offset.

    robopianist's ``MidiFile.trim_silence`` ends at ``seq.notes[-1].end_time``, the end of the last note in
    sequence order, which cuts the tail of the song when an earlier note is held longer (a segment then ran
    fewer steps than its notes last: TwinkleTwinkleRousseau 195 instead of 197).
    """
    from note_seq import sequences_lib

    notes = midi.seq.notes
    if not notes:
        return midi
    start, end = min(n.start_time for n in notes), max(n.end_time for n in notes)
    return midi_file.MidiFile(seq=sequences_lib.extract_subsequence(midi.seq, start, end))


class PianoverseTask(PianoWithShadowHands):
    """PianoWithShadowHands with RP1M's settings (options), fingertip observables and the OT fingering reward."""

    def __init__(self, midi: midi_file.MidiFile, options: EnvOptions | None = None) -> None:
        self._options = options or EnvOptions()
        o = self._options
        self._weights = {"ot": o.ot_weight, "press": 1.0, "sustain": 1.0, "collision": o.collision_weight}
        self._weights["energy"] = o.energy_weight
        self._raw_terms: dict[str, float] = dict.fromkeys(REWARD_TERMS, 0.0)
        self._assignment = ot.assign(np.zeros((ot.N_FINGERS, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int))
        self._initial_hand_pos: list[np.ndarray] | None = None
        super().__init__(
            midi=trim_silence(midi) if o.trim_silence else midi,
            n_steps_lookahead=o.n_steps_lookahead,
            trim_silence=False,  # done above
            wrong_press_termination=o.wrong_press_termination,
            initial_buffer_time=o.initial_buffer_time,
            disable_fingering_reward=True,  # no human fingering reward nor observation (RP1M)
            disable_forearm_reward=False,
            disable_colorization=True,
            disable_hand_collisions=o.disable_hand_collisions,
            energy_penalty_coef=1.0,  # raw r_energy; the weight is applied once in _energy_term
            randomize_hand_positions=o.randomize_hand_positions,
            gravity_compensation=o.gravity_compensation,
            change_color_on_activation=o.change_color_on_activation,
            primitive_fingertip_collisions=o.primitive_fingertip_collisions,
            reduced_action_space=o.reduced_action_space,
            physics_timestep=o.physics_timestep,
            control_timestep=o.control_timestep,
        )
        for hand in (self.right_hand, self.left_hand):
            hand.observables.fingertip_positions.enabled = True
        self._rh_root_geoms = [g.full_identifier for g in self.right_hand.root_body.geom]
        self._lh_root_geoms = [g.full_identifier for g in self.left_hand.root_body.geom]

    # Reward.

    def _set_rewards(self) -> None:
        self._reward_fn = composite_reward.CompositeReward(
            ot_fingering_reward=self._ot_term,
            key_press_reward=self._press_term,
            sustain_reward=self._sustain_term,
            collision_reward=self._collision_term,
            energy_reward=self._energy_term,
        )

    def _ot_term(self, physics: mjcf.Physics) -> float:
        on = np.flatnonzero(self._goal_current[:-1])
        targets = ot.key_target_points(
            physics.data.geom_xpos[self._key_geom_ids[on]], self._key_geom_size[on]
        )
        self._assignment = ot.assign(physics.data.site_xpos[self._fingertip_site_ids], targets, on)
        return self._store("ot", ot.ot_reward(self._assignment))

    def _press_term(self, physics: mjcf.Physics) -> float:
        return self._store("press", float(self._compute_key_press_reward(physics)))

    def _sustain_term(self, physics: mjcf.Physics) -> float:
        return self._store("sustain", float(self._compute_sustain_reward(physics)))

    def _collision_term(self, physics: mjcf.Physics) -> float:
        return self._store("collision", 0.0 if self.forearm_collision(physics) else 1.0)

    def forearm_collision(self, physics: mjcf.Physics) -> bool:
        """robopianist's forearm test (``collision_utils.has_collision`` on the root-body geoms), vectorised.

        robopianist matches contact geom *names* by prefix, so the forearm's ``.../unnamed_geom_1`` .. ``_3`` also
        match ``unnamed_geom_10`` .. ``_39`` (most of the hand): its "forearm" reward really penalises most
        hand-hand contacts. RP1M used that code, so the id masks of :meth:`_resolve_ids` reproduce exactly that
        set; a test checks this against ``has_collision`` itself.
        """
        if physics.data.ncon == 0:
            return False
        contact = physics.data.contact
        g1, g2 = contact.geom1, contact.geom2
        close = contact.dist <= collision_utils._DEFAULT_COLLISION_MARGIN
        rh, lh = self._rh_geom_mask, self._lh_geom_mask
        return bool(np.any(close & ((rh[g1] & lh[g2]) | (rh[g2] & lh[g1]))))

    def _energy_term(self, physics: mjcf.Physics) -> float:
        return self._store("energy", float(self._compute_energy_reward(physics)))

    def _store(self, name: str, raw: float) -> float:
        self._raw_terms[name] = raw
        return self._weights[name] * raw

    # Composer hooks.

    def initialize_episode(self, physics: mjcf.Physics, random_state: np.random.RandomState) -> None:
        self._restore_hand_poses(physics)
        super().initialize_episode(physics, random_state)
        self._resolve_ids(physics)
        self._raw_terms = dict.fromkeys(REWARD_TERMS, 0.0)
        self._assignment = ot.assign(np.zeros((ot.N_FINGERS, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int))
        self._key_downs_reset(physics)

    # Key-down times at physics-substep resolution (the onset metric, pianoverse.metrics.key_down_events).

    def _key_downs_reset(self, physics: mjcf.Physics) -> None:
        joints = physics.bind(self.piano.joints)
        adr = np.asarray(joints.qposadr, dtype=np.int64)
        contiguous = bool(np.all(np.diff(adr) == 1))
        self._key_qpos_adr = slice(int(adr[0]), int(adr[-1]) + 1) if contiguous else adr  # a view when it can
        self._qpos = physics.data.qpos  # MjData's own buffer (the physics is not recompiled between episodes)
        self._key_down_level = np.asarray(joints.range)[:, 1] - KEY_DOWN_MARGIN
        self._key_q = np.array(self._qpos[self._key_qpos_adr])
        self._key_down = self._key_q >= self._key_down_level
        self._n_substeps = 0
        self._step_downs: list[np.ndarray] = []

    def before_step(self, physics: mjcf.Physics, action: np.ndarray, random_state) -> None:
        self._step_downs = []
        super().before_step(physics, action, random_state)

    def after_substep(self, physics: mjcf.Physics, random_state) -> None:
        super().after_substep(physics, random_state)
        q = self._qpos[self._key_qpos_adr]
        down = q >= self._key_down_level
        if (down > self._key_down).any():  # a key went down during this substep
            dt = self._options.physics_timestep
            rows = np.stack([self._key_q, q])
            ev = metrics.key_down_events(
                rows, self._key_down_level, dt, self._n_substeps * dt, self._key_down
            )
            self._step_downs.append(ev)
        self._key_q[:] = q
        self._key_down = down
        self._n_substeps += 1

    @property
    def last_step_key_downs(self) -> np.ndarray:
        """(n, 2) [time s since the episode start, key] of the keys that went down during the last step."""
        return np.concatenate(self._step_downs) if self._step_downs else np.zeros((0, 2))

    def score_onsets(self) -> np.ndarray:
        """(n, 2) [onset s, key] of every note as the env plays it (after stretch, trim and initial buffer)."""
        buffer = round(self._initial_buffer_time / self.control_timestep) * self.control_timestep
        notes = [(n.start_time + buffer, n.pitch - MIN_MIDI_PITCH_PIANO) for n in self._midi.seq.notes]
        return np.asarray(sorted(notes), dtype=np.float64).reshape(-1, 2)

    def _randomize_initial_hand_positions(self, physics: mjcf.Physics, random_state) -> None:
        """robopianist's random offset (if on), then ``EnvOptions.hand_offset``, both along the keyboard (y)."""
        super()._randomize_initial_hand_positions(physics, random_state)
        if self._options.hand_offset:
            for hand in (self.right_hand, self.left_hand):
                hand.shift_pose(physics, (0.0, self._options.hand_offset, 0.0))

    def _restore_hand_poses(self, physics: mjcf.Physics) -> None:
        """Undo the last episode's ``randomize_hand_positions`` offset before drawing a new one.

        robopianist shifts the hands with ``Entity.shift_pose``, which writes the attachment body's position
        into the *model*; without recompiling the physics (robopianist's default, and ours) the offsets would add
        up across episodes and the same seed would not give the same episode.
        """
        hands = (self.right_hand, self.left_hand)
        if self._initial_hand_pos is None:
            self._initial_hand_pos = [np.array(h.get_pose(physics)[0]) for h in hands]
        for hand, pos in zip(hands, self._initial_hand_pos, strict=True):
            hand.set_pose(physics, position=pos)

    def _resolve_ids(self, physics: mjcf.Physics) -> None:
        """Cache MuJoCo ids each episode, so the per-step OT and collision test read plain arrays, not bindings."""
        key_geoms = [key.geom[0] for key in self.piano.keys]
        self._key_geom_ids = np.asarray(physics.bind(key_geoms).element_id, dtype=np.int64)
        self._key_geom_size = np.array(physics.model.geom_size[self._key_geom_ids])
        sites = list(self.right_hand.fingertip_sites) + list(self.left_hand.fingertip_sites)
        self._fingertip_site_ids = np.asarray(physics.bind(sites).element_id, dtype=np.int64)
        names = [physics.model.id2name(i, "geom") or "" for i in range(physics.model.ngeom)]
        self._rh_geom_mask = np.array([n.startswith(tuple(self._rh_root_geoms)) for n in names])
        self._lh_geom_mask = np.array([n.startswith(tuple(self._lh_root_geoms)) for n in names])

    # Accessors used by the gymnasium env and the metrics.

    @property
    def options(self) -> EnvOptions:
        return self._options

    @property
    def reward_terms(self) -> dict[str, float]:
        """The unweighted terms of the last reward (``r_ot``, ``r_press``, ... of the module docstring)."""
        return dict(self._raw_terms)

    @property
    def reward_weights(self) -> dict[str, float]:
        return dict(self._weights)

    @property
    def ot_assignment(self) -> ot.Assignment:
        return self._assignment

    @property
    def goal_current(self) -> np.ndarray:
        """The (89,) goal row the last step was scored against: 88 keys + sustain."""
        return self._goal_current

    @property
    def n_song_steps(self) -> int:
        """Steps in the song after trim / stretch / buffer: the episode ends after this many steps."""
        return len(self._notes)

    @property
    def notes(self) -> list:
        return self._notes

    def use_live_goal(self, notes: Sequence, sustains: Sequence[float]) -> None:
        """Play a goal the caller reveals while the episode runs, instead of the song's (score following).

        ``notes[t]`` holds objects with a ``.key`` (0..87) for step ``t``, ``sustains[t]`` the pedal; robopianist
        reads them at every observation, so rows the caller writes before a step are what the policy sees and is
        scored against. The episode lasts ``len(notes)`` steps. Call before ``reset()``.
        """
        if len(notes) != len(sustains) or len(notes) == 0:
            raise ValueError(
                f"live goal needs as many sustain rows as note rows (> 0): {len(notes)} vs {len(sustains)}"
            )
        self._notes, self._sustains = notes, sustains

    @property
    def sustains(self) -> list:
        return self._sustains
