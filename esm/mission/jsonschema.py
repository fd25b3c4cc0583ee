"""The JSON Schema of mission files, for editors (`# yaml-language-server: $schema=...`)."""

from __future__ import annotations

from typing import Any

from esm.mission.schema import Mission


def mission_schema() -> dict[str, Any]:
    schema = Mission.model_json_schema(by_alias=True)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "esm mission"
    props = schema.setdefault("properties", {})
    props["extends"] = {"type": "string", "description": "relative path of a mission file this one extends"}
    # a file that extends another may leave out what the base provides
    schema["required"] = ["name"]
    return schema
