"""A study document (nested dicts and lists) written as TOML text, for the tests that
build study files from data: the fuzz of the loader and the key-path tests.

Every table is written inline (``key = { ... }``) and every key quoted, so any dict
of str keys and TOML values (bool, int, float including nan and inf, str, list, dict)
gives a valid TOML document with the same data.
"""
import json
import math


def toml_value(v) -> str:
    """One TOML value: ``toml_value({"a": [1, 2.5, nan]})`` -> ``'{"a" = [1, 2.5, nan]}'``."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # '0.1', '1e+300', '5e-324', '-0.0': all TOML floats
    if isinstance(v, str):
        return json.dumps(v)  # \uXXXX escapes are TOML escapes too
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"not a TOML value: {v!r}")


def toml_document(doc: dict) -> str:
    """A whole document: one ``key = value`` line per top-level key."""
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in doc.items())
