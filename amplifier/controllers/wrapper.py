"""What the wrapping controllers share: an ``inner`` controller validated by the registry.

Not a controller. :class:`WrapperConfig` is the base of the wrappers' configs: its
``inner`` key is any registered controller's mapping (a wrapper may wrap a wrapper),
validated with that controller's own config model, so errors point inside it
(``controllers.2.inner.rho: must be >= 0, got -1``). ``rho`` and ``virtual_mass`` are
read from the inner config, so the scenario's cross checks (``Mp + Mv > 0``) see them.
:class:`Wrapper` builds the inner controller with the same plant and forwards
``rho``, ``virtual_mass`` and the force reference.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, Field, SerializationInfo, field_serializer, field_validator

from amplifier.schema import Strict
from amplifier.controllers.base import Controller, Measurement, PlantInfo


def validate_inner(value: Any) -> BaseModel:
    """An inner controller config: a validated registered config, or a mapping to validate.

    Raises ``ValueError`` for a missing or unknown ``type`` and lets the inner model's
    ``ValidationError`` through, so its error locations are nested under ``inner``.
    """
    from amplifier.controllers import registry

    names = registry.names()
    listed = ", ".join(repr(n) for n in names)
    if isinstance(value, BaseModel):
        name = getattr(value, "type", None)
        if name in names and registry.problem(name) is None and isinstance(
                value, registry.config_model(name)):
            return value
        raise ValueError(f"not the config of a registered controller: {type(value).__name__}")
    if not isinstance(value, Mapping):
        raise ValueError(f"expected a controller mapping with a 'type' ({listed})")
    name = value.get("type")
    if name is None:
        raise ValueError(f"required key 'type' missing; must be one of {listed}")
    if not isinstance(name, str) or name not in names:
        raise ValueError(f"unknown controller {name!r} (registered: {listed})")
    return registry.config_model(name).model_validate(dict(value))


class WrapperConfig(Strict):
    """Base of a wrapper's keys: the ``inner`` controller."""

    inner: BaseModel = Field(description="the wrapped controller: a mapping with a registered "
                                         "'type' and its keys")

    @field_validator("inner", mode="plain")
    @classmethod
    def _inner(cls, v: Any) -> BaseModel:
        return validate_inner(v)

    @field_serializer("inner")
    def _dump_inner(self, v: BaseModel, info: SerializationInfo) -> Any:
        return v.model_dump(mode=info.mode)

    @property
    def rho(self) -> float:
        """The inner controller's ``rho``."""
        return float(getattr(self.inner, "rho", 0.0))

    @property
    def virtual_mass(self) -> float:
        """The inner controller's ``virtual_mass`` kg."""
        return float(getattr(self.inner, "virtual_mass", 0.0))


class Wrapper(Controller):
    """A controller that runs another one (``self.inner``) and modifies what it does."""

    def __init__(self, config: WrapperConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        from amplifier.controllers import registry

        self.inner = registry.build(config.inner, plant, base_dir)
        self.rho = self.inner.rho
        self.virtual_mass = self.inner.virtual_mass

    @property
    def tracks_force(self) -> bool:  # type: ignore[override]
        return self.inner.tracks_force

    def reset(self) -> None:
        super().reset()
        self.inner.reset()

    def run_inner(self, m: Measurement, extra_offset: float = 0.0) -> float:
        """The inner controller's command; ``force_offset`` (set on this wrapper by an outer
        one) plus ``extra_offset`` N is passed on to the inner force reference."""
        self.inner.force_offset = self.force_offset + extra_offset
        u = float(self.inner.sample(m))
        self.force_reference = self.inner.force_reference
        return min(max(u, -1.0), 1.0)

    def applied(self, u: float) -> None:
        """An outer wrapper's applied command; passed on to the inner controller."""
        self.inner.applied(u)

    def storage(self, m: Measurement) -> float:
        return self.inner.storage(m)

    def diagnostics(self) -> dict[str, float]:
        return {f"inner_{k}": v for k, v in self.inner.diagnostics().items()}
