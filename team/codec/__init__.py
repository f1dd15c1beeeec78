"""The team's typed msgpack codec; the contract is `team/codec/contract.py`.

Importing `team.codec` gives the contract's names; the speed layers beside it
(`compiled`, `packing`, `reader`, `arrays`) are imported by the contract itself.
"""

from team.codec.contract import (
    MAX_PAYLOAD_BYTES,
    ArraySpec,
    DecodeError,
    Message,
    decode,
    decode_as,
    decoder_for,
    encode,
    encoder_for,
    message,
    registry,
)

__all__ = [
    "MAX_PAYLOAD_BYTES",
    "ArraySpec",
    "DecodeError",
    "Message",
    "decode",
    "decode_as",
    "decoder_for",
    "encode",
    "encoder_for",
    "message",
    "registry",
]
