"""The JSON Schema of model files, for editors (completion, checks while typing).

Generated from the pydantic models of the components (:mod:`torsionkit.toolkit.components`), so
it says what :func:`~torsionkit.toolkit.modelfile.read_model` accepts: every quantity field
takes an SI number (with its bounds) or a value string with a unit, and names its kind and SI
unit (``x-kind``, ``x-si-unit``); the file's spellings of the arrays (``[[component]]``,
``[[component.stage]]``, ``[[component.gear]]``) stand beside their field names. The schema
checks the form; units, topology and plausibility are checked by ``torsionkit check``.
"""

from __future__ import annotations

import copy
from typing import Any

SCHEMA_ID = "https://torsionkit.org/schema/model-file.json"
"""The schema's identifier."""

# the file's singular array names and the fields they fill (see modelfile._rename_component_list)
_FILE_SPELLINGS = {"components": "component", "stages": "stage", "gears": "gear"}


def model_schema() -> dict[str, Any]:
    """Return the JSON Schema (draft 2020-12) of a model file, as parsed from TOML."""
    # deferred: the model's validators load pydantic's schema machinery only when asked
    from torsionkit.toolkit.modelfile import model_adapter

    schema = copy.deepcopy(model_adapter().json_schema())
    for node in [schema, *schema.get("$defs", {}).values()]:
        _add_file_spellings(node)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["$id"] = SCHEMA_ID
    schema["title"] = "torsionkit model file"
    return schema


def _add_file_spellings(node: dict) -> None:
    properties = node.get("properties")
    if not isinstance(properties, dict):
        return
    for field, spelling in _FILE_SPELLINGS.items():
        if field in properties and spelling not in properties:
            properties[spelling] = properties[field]
            required = node.get("required", [])
            if field in required:  # either spelling
                required.remove(field)
                node.setdefault("anyOf", []).extend(
                    [{"required": [field]}, {"required": [spelling]}]
                )
