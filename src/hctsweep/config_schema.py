"""JSON Schema of the configuration, generated from the definitions in :mod:`hctsweep.config`
(``hctsweep schema`` writes it to workflow/schemas/config.schema.yaml; a test keeps that file
in sync).  Call it as :func:`hctsweep.config.json_schema`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import fields

from .config import SECTIONS

__all__ = ["json_schema"]


def _field_schema(f: dataclasses.Field) -> dict:
    meta = f.metadata
    if meta.get("grid"):
        return {"type": ["object", "null"], "additionalProperties": {"type": "array", "minItems": 1},
                "default": {}, "description": meta["doc"]}
    if meta.get("bounds"):
        pair = {"type": "array", "items": {"type": "number", "exclusiveMinimum": 0}, "minItems": 2, "maxItems": 2}
        return {"type": "object", "additionalProperties": pair, "minProperties": 1, "maxProperties": 2,
                "default": {k: list(v) for k, v in f.default_factory()}, "description": meta["doc"]}
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    desc = meta["doc"] + (f" [{meta['unit']}]" if meta["unit"] else "")
    if meta["choices"] is not None:
        return {"type": "string", "enum": list(meta["choices"]), "default": default, "description": desc}
    bounds = {}
    for k, js in (("gt", "exclusiveMinimum"), ("ge", "minimum"), ("lt", "exclusiveMaximum"), ("le", "maximum")):
        if meta[k] is not None:
            bounds[js] = meta[k]
    if isinstance(default, tuple):
        item = {"type": "number", **bounds}
        s = {"type": "array", "items": item, "uniqueItems": True, "default": list(default), "description": desc}
        if meta["min_items"]:
            s["minItems"] = meta["min_items"]
        return s
    if isinstance(default, str):
        return {"type": "string", "default": default, "description": desc}
    kind = "integer" if isinstance(default, int) and not isinstance(default, bool) else "number"
    return {"type": kind, **bounds, "default": default, "description": desc}


def json_schema() -> dict:
    """JSON Schema of the config (the source of workflow/schemas/config.schema.yaml)."""
    props = {}
    for name, cls in SECTIONS.items():
        props[name] = {
            "type": "object",
            "description": (cls.__doc__ or "").strip().splitlines()[0],
            "additionalProperties": False,
            "default": {},
            "properties": {f.name: _field_schema(f) for f in fields(cls)},
        }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "hctsweep configuration",
        "description": "Generated from src/hctsweep/config.py by `hctsweep schema`; do not edit by hand.",
        "type": "object",
        "additionalProperties": False,
        "properties": props,
    }
