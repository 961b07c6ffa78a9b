"""The MAVLink signing key from what the operator gave: 64 hex digits or a passphrase.

MAVProxy's `signing setup` takes a passphrase and uses its SHA-256; a key
written out is 32 bytes in 64 hex digits. A value that looks like hex (an
`0x` prefix, or 32 or more characters all but a few of them hex digits) must
be a whole key: a mistyped or truncated key must not silently become a
passphrase, which would sign with a key no vehicle has. Errors name the
variable and what is wrong, never the value.
"""

from __future__ import annotations

import hashlib
import string

from bee_gcs.errors import InputError

KEY_BYTES = 32
_HEX = frozenset(string.hexdigits)
_LOOKS_HEX_LEN = 32  # this long and all hex: meant as a key
_NEAR_HEX_MISSES = 4  # key-length values with this few non-hex characters: a typo


def signing_key_from(value: str, *, source: str) -> bytes:
    """The 32-byte key; InputError (exit 2) for a malformed hex key. `source` names the value."""
    text = value.strip()
    digits = text[2:] if text[:2].lower() == "0x" else text
    misses = sum(c not in _HEX for c in digits)
    looks_hex = text != digits or (
        len(digits) >= _LOOKS_HEX_LEN
        and (misses == 0 or (len(digits) == 2 * KEY_BYTES and misses <= _NEAR_HEX_MISSES))
    )
    if not looks_hex:
        return hashlib.sha256(value.encode()).digest()
    if misses:
        first = next(i for i, c in enumerate(digits) if c not in _HEX)
        raise InputError(
            f"{source}: looks like a hex signing key but character {first + 1} is not a hex digit"
        )
    if len(digits) != 2 * KEY_BYTES:
        raise InputError(
            f"{source}: looks like a hex signing key but has {len(digits)} hex digits; "
            f"a key has {2 * KEY_BYTES} (32 bytes), or give a passphrase"
        )
    return bytes.fromhex(digits)
