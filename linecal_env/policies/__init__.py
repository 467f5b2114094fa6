"""Adjustment policies: given the two cross readings, choose the next tool-frame jog.

The one registry of policies is here. Built in: :data:`PolicyName` (the run config's
``policy``), :data:`POLICIES` (name → factory) and :data:`POLICY_NAMES`. Anyone else's policy
is reached by a *spec* that :func:`make_policy` and :func:`check_policy_spec` also accept
(:mod:`linecal_env.policies.external`): an import path ``module:Class`` or the name of a
``linecal.policies`` entry point of an installed package. The learned policy is imported only
when it is made: it needs the optional ``rl`` extra (Stable-Baselines3, torch).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Literal, get_args

from linecal_env.policies.base import AdjustmentPolicy, PolicyContext
from linecal_env.policies.external import (
    ENTRY_POINT_GROUP,
    PolicySpecError,
    build_policy,
    external_factory,
    installed_policies,
)
from linecal_env.policies.jacobian import JacobianPolicy
from linecal_env.policies.thesis import ThesisPolicy

#: The policies by name, as run configs, ``linecal bench --policies`` and the reports spell them.
PolicyName = Literal["thesis", "jacobian", "learned"]


def _learned(model_path: str | Path | None) -> AdjustmentPolicy:
    from linecal_env.policies.learned import DEFAULT_MODEL, LearnedPolicy  # the rl extra

    return LearnedPolicy(model_path or DEFAULT_MODEL)


#: name → factory of a fresh policy; the argument is the learned policy's model (None: shipped).
POLICIES: dict[str, Callable[[str | Path | None], AdjustmentPolicy]] = {
    "thesis": lambda _model: ThesisPolicy(),
    "jacobian": lambda _model: JacobianPolicy(),
    "learned": _learned,
}
POLICY_NAMES: tuple[str, ...] = get_args(PolicyName)  # tests check POLICIES has exactly these


def available_policies() -> str:
    """The choices, for messages: built-in names, installed entry points, the import-path form."""
    installed = [name for name in installed_policies() if name not in POLICIES]
    extra = f"; installed ({ENTRY_POINT_GROUP} entry points): {', '.join(installed)}" if installed else ""
    return f"{', '.join(POLICY_NAMES)}{extra}; or an import path module:Class"


def _factory(spec: str) -> Callable[[str | Path | None], AdjustmentPolicy]:
    if spec in POLICIES:  # a built-in name wins over an entry point of the same name
        return POLICIES[spec]
    external = external_factory(spec)
    if external is None:
        raise PolicySpecError(f"unknown policy {spec!r}; choose from {available_policies()}")
    return lambda _model: build_policy(external, f"policy {spec!r}")


def make_policy(name: str, model_path: str | Path | None = None) -> AdjustmentPolicy:
    """A fresh policy by built-in name, entry-point name or import path ``module:Class`` (the
    learned one loads ``model_path`` or the shipped model; other policies ignore it).

    Raises :class:`PolicySpecError` (a ValueError) for a spec that does not give a policy."""
    return _factory(name.strip())(model_path)


def check_policy_spec(spec: str) -> None:
    """Raise :class:`PolicySpecError` unless ``spec`` names a policy that can be built, by
    building one (imports the module, runs the constructor). The learned policy's model is
    checked by its loader, not here."""
    spec = spec.strip()
    if spec not in POLICIES:
        make_policy(spec)


__all__ = ["ENTRY_POINT_GROUP", "POLICIES", "POLICY_NAMES", "AdjustmentPolicy", "JacobianPolicy", "PolicyContext",
           "PolicyName", "PolicySpecError", "ThesisPolicy", "available_policies", "check_policy_spec", "make_policy"]
