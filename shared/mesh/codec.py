"""MessagePack encoding of the wire schema, and decoding that validates.

One encoder for every type; one decoder per type (msgspec decoders are typed, which is what
makes decoding a validation). `ANY_DECODER` decodes whatever tagged message arrives, for tools
like `radswarm tap` that do not know the type in advance.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

import msgspec

from shared.messages import AnyMessage, Message

T = TypeVar("T", bound=Message)

_ENCODER = msgspec.msgpack.Encoder()

DecodeError = (msgspec.ValidationError, msgspec.DecodeError)
"""What a bad payload raises: catch exactly these, count them, go on."""


def encode(message: Message) -> bytes:
    """MessagePack bytes of a message (its `schema` tag included)."""
    return _ENCODER.encode(message)


class Codec(Generic[T]):
    """Decode one message type: `decode(payload)` validates and returns the message, or raises
    one of `DecodeError` with the field path. It is the msgspec decoder's own bound method
    (no Python frame in between: it runs once per received sample)."""

    def __init__(self, message_type: type[T]) -> None:
        self.message_type = message_type
        self.decode: Callable[[bytes | bytearray | memoryview], T] = msgspec.msgpack.Decoder(
            message_type
        ).decode


ANY_DECODER: msgspec.msgpack.Decoder[AnyMessage] = msgspec.msgpack.Decoder(AnyMessage)
