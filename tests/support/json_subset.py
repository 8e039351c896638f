"""Validation against the JSON Schema subset etgoa_msgs.feed_types and the MCAP frame schema use
(type, properties, required, items, additionalProperties, enum, minimum), for machines without
the jsonschema package; with it, the tests use the real validator."""
from __future__ import annotations

_TYPES = {"object": dict, "array": list, "string": str, "boolean": bool, "null": type(None)}


def _is(kind: str, value) -> bool:
    if kind == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, _TYPES[kind])


def errors(schema: dict, value, where: str = "$") -> list[str]:
    out = []
    kinds = schema.get("type")
    if kinds is not None:
        kinds = [kinds] if isinstance(kinds, str) else kinds
        if not any(_is(k, value) for k in kinds):
            return [f"{where}: {value!r} is not {kinds}"]
    if "enum" in schema and value not in schema["enum"]:
        out.append(f"{where}: {value!r} not in {schema['enum']}")
    if "minimum" in schema and _is("number", value) and value < schema["minimum"]:
        out.append(f"{where}: {value!r} < {schema['minimum']}")
    if isinstance(value, dict):
        out += [f"{where}: {k} is required" for k in schema.get("required", ()) if k not in value]
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for k, v in value.items():
            if k in props:
                out += errors(props[k], v, f"{where}.{k}")
            elif isinstance(extra, dict):
                out += errors(extra, v, f"{where}.{k}")
    if isinstance(value, list) and "items" in schema:
        for i, v in enumerate(value):
            out += errors(schema["items"], v, f"{where}[{i}]")
    return out


def validator(schema: dict):
    """A function raising AssertionError with every error of a value against `schema`."""
    try:
        import jsonschema
    except ImportError:
        def check(value):
            found = errors(schema, value)
            assert not found, found
        return check
    real = jsonschema.Draft202012Validator(schema)

    def check(value):
        found = [f"{list(e.absolute_path)}: {e.message}" for e in real.iter_errors(value)]
        assert not found, found
    return check
