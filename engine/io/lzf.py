"""LZF (liblzf) block decompression, as used by PCD's DATA binary_compressed, and a literal-only encoder.

The stream is a sequence of tokens. A control byte c < 32 starts a literal run of c + 1 bytes.
Otherwise it is a back-reference: length (c >> 5) + 2 (when c >> 5 == 7 a further byte adds to the
length) copied from `((c & 31) << 8) + next byte + 1` bytes back in the output; the copy may overlap
its own output (a repeating pattern). The loop runs once per token, and each token copies whole
slices, so float data (mostly long literal runs) decodes at tens of MB/s.
"""
from __future__ import annotations


class LzfError(ValueError):
    """The compressed stream is corrupt or does not decode to the expected size."""


def lzf_decompress(data: bytes, output_size: int) -> bytes:
    """Decode the LZF block `data`, which must expand to exactly `output_size` bytes; returns the bytes."""
    out = bytearray(output_size)
    src = memoryview(data)
    n_in = len(data)
    i = o = 0
    while i < n_in:
        ctrl = data[i]
        i += 1
        if ctrl < 32:
            length = ctrl + 1
            if i + length > n_in or o + length > output_size:
                raise LzfError(f"literal run at input byte {i - 1} runs past the end of the block")
            out[o:o + length] = src[i:i + length]
            i += length
            o += length
            continue
        length = ctrl >> 5
        if length == 7:
            if i >= n_in:
                raise LzfError("block ends inside a back-reference")
            length += data[i]
            i += 1
        if i >= n_in:
            raise LzfError("block ends inside a back-reference")
        ref = o - ((ctrl & 31) << 8) - data[i] - 1
        i += 1
        length += 2
        if ref < 0 or o + length > output_size:
            raise LzfError(f"back-reference at input byte {i - 2} points outside the output")
        distance = o - ref
        if distance >= length:
            out[o:o + length] = out[ref:ref + length]
        else:  # overlapping copy: the last `distance` bytes repeat
            pattern = bytes(out[ref:o])
            out[o:o + length] = (pattern * (length // distance + 1))[:length]
        o += length
    if o != output_size:
        raise LzfError(f"block decodes to {o} bytes, expected {output_size}")
    return bytes(out)


def lzf_compress_literal(data: bytes) -> bytes:
    """Encode `data` as a valid LZF stream of literal runs only (no compression: 1 byte per 32 added)."""
    view = memoryview(data)
    parts = []
    for start in range(0, len(data), 32):
        chunk = view[start:start + 32]
        parts.append(bytes((len(chunk) - 1,)))
        parts.append(chunk.tobytes())
    return b"".join(parts)
