"""Every message decoder: random bytes and mutated valid payloads give a message or a
`msgspec` DecodeError/ValidationError, never anything else."""

from __future__ import annotations

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from shared.mesh.codec import ANY_DECODER, Codec, encode
from shared.messages import ALL_MESSAGES, Message
from tests.strategies import messages

from .conftest import TIMEOUT_S, fuzz_settings, mutated

pytestmark = pytest.mark.timeout(TIMEOUT_S)

ERRORS = (msgspec.ValidationError, msgspec.DecodeError)


def _decode_or_clear_error(codec: Codec, payload: bytes) -> None:
    try:
        message = codec.decode(payload)
    except ERRORS as error:
        assert str(error)  # a message that names the problem
        return
    assert isinstance(message, Message)


@pytest.mark.parametrize("message_type", ALL_MESSAGES, ids=lambda t: t.__name__)
@fuzz_settings
@given(data=st.data())
def test_random_and_mutated_payloads(message_type: type[Message], data: st.DataObject) -> None:
    codec = Codec(message_type)
    _decode_or_clear_error(codec, data.draw(st.binary(max_size=512), label="random"))
    valid = encode(data.draw(messages(message_type), label="message"))
    payload = data.draw(mutated(valid), label="mutated")
    _decode_or_clear_error(codec, payload)
    _decode_or_clear_error(ANY_DECODER, payload)  # the tap/recorder decoder of any message
