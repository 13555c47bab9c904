"""Start a run from a checkpoint whose observation lacks inputs this config adds (``init_from`` only).

``task=drive`` adds the goal paddock to the observation and the global state (``obs.goal``), so an
encirclement policy's networks read fewer inputs than a drive run feeds them. Such a checkpoint still starts
the run: each network's first layer gets a zero weight column for every added input and keeps its trained
columns for the others, matched by slice name (:mod:`herdctl.env.layout`). With the added inputs weighted
zero the widened networks compute what the checkpoint's computed, to float rounding, whatever the new
inputs hold, and training then learns their weights. The same idea as ``critic_zero_inputs`` in
:class:`herdctl.train.policy.CentralisedMlpExtractor`, for an input added after the checkpoint was made.

Only options this module names widen (:data:`WIDENING_OPTIONS`); any other layout difference is refused as
before (:func:`herdctl.train.checks.check_checkpoint`). Resuming a run never widens: a run continues on the
observation it started with.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import torch as th

from herdctl.env.config import HerdingEnvConfig
from herdctl.env.layout import Layout, concatenate, observation_layout, state_layout

# obs options whose slices a checkpoint without them can be widened to: the option and its off value
WIDENING_OPTIONS: dict[str, Any] = {"goal": False}
ACTOR_FIRST = "mlp_extractor.policy_net.0.weight"  # (hidden, actor inputs)
CRITIC_FIRST = "mlp_extractor.value_net.0.weight"  # (hidden, actor inputs + global state)
STATE_PREFIX = "state/"


@dataclasses.dataclass(frozen=True)
class Widening:
    """The layouts of a config and of the narrower one its checkpoint was trained on.

    :param actor, narrow_actor: the actor's observation layout, this config's and the checkpoint's.
    :param slot, narrow_slot: the training slot's ``[observation | global state]`` layout, the same two.
    :param added: names of the slices this config adds (``state/`` prefixed in the global state).
    """

    actor: Layout
    narrow_actor: Layout
    slot: Layout
    narrow_slot: Layout
    added: tuple[str, ...]

    def widen(self, policy: Mapping[str, th.Tensor]) -> dict[str, th.Tensor]:
        """The checkpoint's policy state dict with both networks' first layers widened to this config's
        inputs (zero columns for the added slices); every other tensor as it was."""
        out = dict(policy)
        pairs = ((ACTOR_FIRST, self.actor, self.narrow_actor), (CRITIC_FIRST, self.slot, self.narrow_slot))
        for key, new, old in pairs:
            if key in out:
                out[key] = _widened(out[key], new, old, key)
        return out


def _slot(env: HerdingEnvConfig) -> Layout:
    return concatenate(
        "slot", observation_layout(env.obs, env.world), state_layout(env.world, env.obs), STATE_PREFIX
    )


def widening(env: HerdingEnvConfig) -> Widening | None:
    """The :class:`Widening` from a checkpoint trained without the options of :data:`WIDENING_OPTIONS`
    this config turns on (None where it turns none on: nothing to widen from)."""
    on = {name: off for name, off in WIDENING_OPTIONS.items() if getattr(env.obs, name) != off}
    if not on:
        return None
    narrow = dataclasses.replace(env, obs=dataclasses.replace(env.obs, **on))
    slot, narrow_slot = _slot(env), _slot(narrow)
    old = set(narrow_slot.names)
    return Widening(
        actor=observation_layout(env.obs, env.world),
        narrow_actor=observation_layout(narrow.obs, narrow.world),
        slot=slot,
        narrow_slot=narrow_slot,
        added=tuple(name for name in slot.names if name not in old),
    )


def _widened(weight: th.Tensor, new: Layout, old: Layout, key: str) -> th.Tensor:
    """``weight`` ``(hidden, old.size)`` as ``(hidden, new.size)``: each of ``old``'s slices moved to where
    ``new`` has it, zeros for ``new``'s own."""
    if weight.shape[1] != old.size:
        raise ValueError(f"{key} reads {weight.shape[1]} inputs, the checkpoint's layout has {old.size}")
    out = th.zeros(weight.shape[0], new.size, dtype=weight.dtype)
    for piece in old:
        target = new[piece.name]
        if target.length != piece.length:
            raise ValueError(
                f"slice {piece.name}: {piece.length} values in the checkpoint, {target.length} here"
            )
        out[:, target.index] = weight[:, piece.index]
    return out
