"""The scenario's JSON Schema, for editors (``hpa schema``; docs/reference.md).

pydantic builds the schema of every section from the same models that validate a scenario
(:mod:`amplifier.scenario`), so the fields, defaults, bounds, units (the ``unit`` keyword)
and descriptions are those of the loader. Three places hold what pydantic cannot see,
because the loader takes them by a validator of its own; they are written here:

- ``controller`` (and ``controllers``, and a wrapper's ``inner``): one of the registered
  controllers' config models, chosen by ``type`` (:mod:`amplifier.controllers.registry`,
  plug-ins included);
- ``environment``: one mapping or a list of them;
- ``controllers``: a non-empty list, or null.

The schema is a guide for completion and early warnings: the loader's cross-field checks
(a start inside the stroke, a supply above ambient, ...) are not in it, and ``hpa validate``
stays the judge.
"""

from __future__ import annotations

from typing import Any

DIALECT = "https://json-schema.org/draft/2020-12/schema"
"""The JSON Schema dialect pydantic writes."""
DESCRIPTION = ("A scenario of amplifier (docs/reference.md, 'Scenario YAML'): one YAML "
               "document, SI units, absolute pressures; every section optional except name, "
               "human and controller. 'hpa validate FILE' is the judge: the cross-field "
               "checks are not in this schema.")
"""The schema's top-level description (what an editor shows for the document)."""


def scenario_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario document (a JSON-compatible dict).

    Returns
    -------
    dict
        ``$schema``, ``title`` and the top-level scenario object, every section and every
        registered controller's config under ``$defs``.
    """
    from pydantic.json_schema import models_json_schema

    from amplifier.controllers import registry
    from amplifier.limits import MAX_ENVIRONMENTS
    from amplifier.scenario import Scenario

    configs = [registry.config_model(name) for name in registry.names()]
    refs, top = models_json_schema([(m, "validation") for m in [Scenario, *configs]],
                                   ref_template="#/$defs/{model}")
    defs: dict[str, Any] = top["$defs"]
    scenario_name = refs[(Scenario, "validation")]["$ref"].rsplit("/", 1)[-1]
    schema = defs.pop(scenario_name)
    controller = {"$ref": "#/$defs/Controller"}
    defs["Controller"] = {
        "title": "Controller",
        "description": "a registered controller (hpa list), chosen by its 'type'",
        "oneOf": [refs[(m, "validation")] for m in configs],
        "discriminator": {"propertyName": "type",
                          "mapping": {name: refs[(m, "validation")]["$ref"]
                                      for name, m in zip(registry.names(), configs)}},
    }
    for m in configs:
        props = defs[refs[(m, "validation")]["$ref"].rsplit("/", 1)[-1]].get("properties", {})
        if "inner" in props:
            props["inner"] = {**controller, "description": props["inner"].get("description", "")}
    props = schema["properties"]
    props["controller"] = {**controller, "description": props["controller"]["description"]}
    props["controllers"] = {
        "description": props["controllers"]["description"], "default": None,
        "anyOf": [{"type": "array", "items": controller, "minItems": 1,
                   "maxItems": MAX_ENVIRONMENTS},
                  {"type": "null"}]}
    env = props["environment"]
    one = env["items"]
    props["environment"] = {
        "description": env["description"], "default": env.get("default"),
        "anyOf": [one, {"type": "array", "items": one, "minItems": 1,
                        "maxItems": MAX_ENVIRONMENTS}]}
    schema.update(title="amplifier scenario", description=DESCRIPTION)
    return {"$schema": DIALECT, **schema, "$defs": _reachable(schema, defs)}


def _reachable(schema: dict, defs: dict) -> dict:
    """The entries of ``defs`` that ``schema`` refers to, directly or through others
    (pydantic also lists the placeholders of the fields replaced above)."""
    prefix = "#/$defs/"
    seen: set[str] = set()
    todo = [schema]
    while todo:
        node = todo.pop()
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith(prefix):
                name = ref[len(prefix):]
                if name not in seen and name in defs:
                    seen.add(name)
                    todo.append(defs[name])
            todo.extend(node.values())
        elif isinstance(node, list):
            todo.extend(node)
    return {name: defs[name] for name in defs if name in seen}
