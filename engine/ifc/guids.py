"""Deterministic GlobalIds: derived from the project's identity and the element id, so that
- the same input always gives the same GlobalIds (and bytes),
- re-exporting a project after an edit keeps the GlobalIds of every unchanged element (and of its
  relationships),
- two different projects that happen to use the same element ids ("w-1") get different GlobalIds
  (a model federated from both in a BIM tool has no clashes)."""
from __future__ import annotations

import base64
import hashlib
import os
import uuid

import ifcopenshell

#: Root namespace of every cloud2ifc GlobalId; a project's namespace is uuid5(this, project identity).
GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "https://cloud2ifc/ifc/globalid")


def project_identity(project_uid: str, project_name: str, origin_m, origin_step_m: float = 1.0) -> str:
    """The text that identifies a project for its GlobalIds: "uid:<project_uid>" when the project
    has a stable identifier (params.project.project_uid), else its name and its survey origin
    (Building.origin) rounded to origin_step_m metres, so that re-registering the same scan to
    within centimetres keeps the identity."""
    if project_uid.strip():
        return f"uid:{project_uid.strip()}"
    rounded = ",".join(str(int(round(float(v) / origin_step_m))) for v in origin_m)
    return f"name:{project_name.strip()}|origin:{rounded}|step:{origin_step_m:g}"


#: Bytes read from each end of an input file for its content identity (content_uid).
CONTENT_SAMPLE_BYTES = 1 << 20


def content_uid(paths, sample_bytes: int = CONTENT_SAMPLE_BYTES) -> str:
    """A project identifier derived from the input files' content (a UUID string): the SHA-256 of
    each file's size and its first and last `sample_bytes` bytes, over the files in any order.
    The same scan gives the same identifier wherever it is copied to; a different scan (or one
    edited anywhere in its first or last megabyte, or of another size) gives another. Reads at most
    2 * sample_bytes per file. OSError for a file that cannot be read."""
    digests = []
    for path in paths:
        digest = hashlib.sha256()
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            digest.update(size.to_bytes(8, "little"))
            digest.update(f.read(sample_bytes))
            if size > sample_bytes:
                f.seek(max(size - sample_bytes, sample_bytes))
                digest.update(f.read(sample_bytes))
        digests.append(digest.digest())
    combined = hashlib.sha256(b"".join(sorted(digests))).digest()
    return str(uuid.UUID(bytes=combined[:16], version=4))


class GuidSource:
    """Makes the GlobalIds of one project: `guids("IfcWall:w-12")` is the 22-character IFC GlobalId
    of that key within the project named by `identity` (see project_identity)."""

    def __init__(self, identity: str):
        self.identity = identity
        self.namespace = uuid.uuid5(GUID_NAMESPACE, identity)

    def __call__(self, key: str) -> str:
        return name_guid(self.namespace, key)


#: Standard base64's digits to IFC's GlobalId digits (both in value order).
_TO_IFC_DIGITS = str.maketrans("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/",
                               "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_$")


def name_guid(namespace: uuid.UUID, key: str) -> str:
    """The IFC GlobalId of uuid.uuid5(namespace, key): the same 22 characters as
    ifcopenshell.guid.compress(uuid.uuid5(namespace, key).hex) (a test checks), computed without
    the UUID object and the hex round trip, which took a tenth of an export's time."""
    digest = bytearray(hashlib.sha1(namespace.bytes + key.encode("utf-8")).digest()[:16])
    digest[6] = (digest[6] & 0x0F) | 0x50  # version 5
    digest[8] = (digest[8] & 0x3F) | 0x80  # RFC 4122 variant
    # IFC writes the 128 bits as one 2-bit digit and 21 6-bit ones: base64 of the bits after 4 zero
    # bits (and 12 more to fill 18 bytes, the last two digits, dropped)
    value = int.from_bytes(digest, "big") << 12
    return base64.b64encode(value.to_bytes(18, "big")).decode("ascii")[:22].translate(_TO_IFC_DIGITS)


def relationship_key(ifc_class: str, *values) -> str:
    """The GlobalId key of a relationship of `ifc_class` relating `values` (its attributes after
    Description: entities by their GlobalIds, lists of them sorted, others by class or value), so
    that a relationship keeps its GlobalId as long as it relates the same objects."""
    return "|".join([ifc_class] + [_reference_key(v) for v in values])


def _reference_key(value) -> str:
    if isinstance(value, ifcopenshell.entity_instance):
        return value.get_argument(0) if value.is_a("IfcRoot") else value.is_a()  # IfcRoot.GlobalId
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(sorted(_reference_key(v) for v in value)) + "]"
    return str(value)


def derived_guid(key: str) -> str:
    """GlobalId of an entity that belongs to another one whose (project-specific) GlobalId is part
    of `key`, e.g. a property set: f"{product.GlobalId}|Pset_WallCommon"."""
    return name_guid(GUID_NAMESPACE, key)
