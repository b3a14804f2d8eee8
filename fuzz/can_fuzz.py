"""atheris harness: the CAN frame decoders on arbitrary bytes.

Classic and CAN FD encoder frames (orchestrator/can/codec.py FrameCodec.decode: length, CRC-8, counts, counter)
and FMI-LS-BUS operation buffers (orchestrator/can/lsbus.py decode_all). Refusals are the typed FrameError /
LsBusError; any other exception, a crash or a hang is a finding. Byte 0 picks the decoder, the rest is the frame.
A decoded frame must re-encode to a frame decoding to the same values, a decoded LS-BUS buffer to the same bytes.
    python -m fuzz.can_fuzz [libFuzzer options] [corpus dirs]"""
import sys

import atheris

# Our decoders and the DBC libraries they call are instrumented; numpy, asyncio and the rest of what importing
# orchestrator.can pulls in are not (instrumenting them cost tens of seconds per run and guided nothing).
with atheris.instrument_imports(include=["orchestrator", "cantools", "bitstruct"]):
    from orchestrator.can import lsbus
    from orchestrator.can.codec import codec_for
    from orchestrator.can.dbc import MessageSpec
    from orchestrator.can.errors import FrameError

CODECS = [codec_for(MessageSpec("EncClassic", 0x101, False, (1e-4, 1e-4))),
          codec_for(MessageSpec("EncFd", 0x1ABCDE, True, (1e-6,) * 4))]


def test_one_input(data: bytes) -> None:
    if not data:
        return
    choice, frame = data[0] % 3, data[1:]
    if choice < 2:
        codec = CODECS[choice]
        try:
            decoded = codec.decode(frame)
        except FrameError:
            return
        again, saturated = codec.encode(decoded.counts, decoded.seq, saturate=False)
        if codec.decode(again) != decoded or saturated:   # bytes may differ in unused padding, values may not
            raise AssertionError(f"round trip differs: {frame.hex()} -> {decoded} -> {again.hex()}")
        return
    try:
        operations = lsbus.decode_all(frame)
    except lsbus.LsBusError:
        return
    again = b"".join(lsbus.encode(op) for op in operations)
    if again != frame:
        raise AssertionError(f"LS-BUS round trip differs: {frame.hex()} -> {again.hex()}")


def main() -> None:
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
