"""The one base of LineCal's config models (robot, cell, hardware and run configs).

:class:`StrictModel` refuses unknown keys (a misspelt key is an error, not a silent default)
and NaN or infinity in any number (a typo cannot switch a bound off). A model that must accept
them says so in its own ``model_config``; pydantic merges it with this one.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """A config section: unknown keys and NaN/infinity are refused."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def deep_merge(base: dict, overrides: dict) -> dict:
    """``base`` with ``overrides`` put in, nested dicts merged key by key (neither changed)."""
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out
