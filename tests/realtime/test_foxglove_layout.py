"""docs/foxglove_layout.json: the saved Foxglove layout shows only channels the live view
publishes, and fields their schemas have."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from qorl.realtime.channels import SCHEMAS, TOPICS

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove_layout.json"


def _panels(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert node["direction"] in ("row", "column") and 0 < node["splitPercentage"] < 100
    return _panels(node["first"]) + _panels(node["second"])


def _field_exists(topic: str, path: list[str]) -> bool:
    schema: Any = SCHEMAS[topic]
    for part in path:
        name, index = re.fullmatch(r"(\w+)(\[\d+\])?", part).groups()  # type: ignore[union-attr]
        if "properties" in schema:
            if name not in schema["properties"]:
                return False
            schema = schema["properties"][name]
        elif "additionalProperties" in schema:
            schema = schema["additionalProperties"]
        else:
            return False
        if index is not None:
            if "array" not in schema["type"]:
                return False
            schema = schema["items"]
    return True


def test_the_layout_shows_what_the_live_view_publishes() -> None:
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    panels = _panels(layout["layout"])
    assert sorted(panels) == sorted(layout["configById"])
    kinds = {p.split("!")[0] for p in panels}
    assert kinds == {"3D", "Image", "Plot", "RawMessages"}
    paths = []
    for panel, config in layout["configById"].items():
        if panel.startswith("Plot!"):
            paths += [series["value"] for series in config["paths"]]
        elif panel.startswith("RawMessages!"):
            assert config["topicPath"] in SCHEMAS
        elif panel.startswith("Image!"):
            assert config["imageMode"]["imageTopic"] == "/qorl/camera"
        else:
            assert set(config["topics"]) == {"/qorl/scene"}
    assert len(paths) >= 10
    for value in paths:
        topic, *fields = value.split(".")
        assert topic in TOPICS and _field_exists(topic, fields), value
    # a wrong field is caught
    assert not _field_exists("/qorl/step", ["reward"])
    assert not _field_exists("/qorl/step", ["r[0]"])
