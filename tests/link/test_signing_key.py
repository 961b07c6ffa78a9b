"""Signing keys: 64 hex digits or a passphrase; malformed hex is refused without echoing it."""

from __future__ import annotations

import hashlib

import pytest

from bee_gcs.errors import InputError
from bee_gcs.link.signing import signing_key_from

KEY_HEX = bytes(range(32)).hex()


@pytest.mark.parametrize("value", [KEY_HEX, KEY_HEX.upper(), f"0x{KEY_HEX}", f" {KEY_HEX}\n"])
def test_hex_keys(value: str) -> None:
    assert signing_key_from(value, source="BEE_KEY") == bytes(range(32))


@pytest.mark.parametrize("value", ["correct horse battery staple", "deadbeef", "x" * 64])
def test_passphrases_hash_as_mavproxy_does(value: str) -> None:
    assert signing_key_from(value, source="BEE_KEY") == hashlib.sha256(value.encode()).digest()


@pytest.mark.parametrize(
    ("value", "why"),
    [
        (KEY_HEX[:-1], "has 63 hex digits"),  # truncated
        (KEY_HEX + "0", "has 65 hex digits"),
        (KEY_HEX[:10] + "g" + KEY_HEX[11:], "character 11 is not a hex digit"),  # a typo
        ("0x1234", "has 4 hex digits"),
    ],
)
def test_malformed_hex_is_refused_and_not_echoed(value: str, why: str) -> None:
    with pytest.raises(InputError, match=why) as refused:
        signing_key_from(value, source="link.signing_key_env BEE_KEY")
    assert str(refused.value).startswith("link.signing_key_env BEE_KEY: looks like a hex")
    assert value.strip() not in str(refused.value)
