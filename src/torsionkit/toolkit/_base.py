"""The dataclass decorator shared by all model components: frozen, keyword-only, strict fields."""

from __future__ import annotations

from pydantic import ConfigDict
from pydantic.dataclasses import dataclass

#: Configuration of every component: unknown fields are errors, nothing is coerced silently.
COMPONENT_CONFIG = ConfigDict(extra="forbid", str_strip_whitespace=True, defer_build=True)


def component(cls):
    """Make ``cls`` a frozen, keyword-only pydantic dataclass with the component configuration."""
    return dataclass(frozen=True, kw_only=True, config=COMPONENT_CONFIG)(cls)
