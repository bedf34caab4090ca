#!/usr/bin/env python3
"""Checks the Rust mirrors of the stork_msgs interfaces against the classes rosidl generated for
Python: same fields, same order, same types. Reads JSON from stdin:
{"stork_msgs/TactileState": [["header", "std_msgs/Header"], ...], ...}. Opens no DDS participant.
"""
import importlib
import json
import sys

IDL = {"float64": "double", "float32": "float", "bool": "boolean", "byte": "octet"}


def idl_type(ros):
    if ros.endswith("[]"):
        return f"sequence<{idl_type(ros[:-2])}>"
    return IDL.get(ros, ros)


def generated_class(name):
    package, typ = name.split("/")
    for part in ("Goal", "Result", "Feedback"):
        if typ.endswith("_" + part):
            action = typ[: -len(part) - 1]
            return getattr(getattr(importlib.import_module(f"{package}.action"), action), part)
    if typ.endswith("_Request") or typ.endswith("_Response"):
        service, part = typ.rsplit("_", 1)
        return getattr(getattr(importlib.import_module(f"{package}.srv"), service), part)
    return getattr(importlib.import_module(f"{package}.msg"), typ)


def main():
    mirrors = json.load(sys.stdin)
    failures = 0
    for name, fields in mirrors.items():
        cls = generated_class(name)
        generated = list(cls.get_fields_and_field_types().items())
        # `byte` (octet) and `uint8` are the same single byte on the wire.
        generated = [(f, "uint8" if t == "octet" else t) for f, t in generated]
        ours = [(f, idl_type(t)) for f, t in fields]
        if not generated:
            # An empty type: rosidl puts one placeholder byte on the wire, and so must we.
            generated = [("structure_needs_at_least_one_member", "uint8")]
        if generated != ours:
            failures += 1
            print(f"MISMATCH {name}\n  generated: {generated}\n  rust:      {ours}")
        else:
            print(f"ok {name} ({len(ours)} fields)")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
