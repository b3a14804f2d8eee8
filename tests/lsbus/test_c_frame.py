"""The encoder frame of the LS-BUS FMUs (src_c/lsbus/encoder_frame.c, via the native library) is the frame of the
[can] path: orchestrator/can's cantools codec (encoders.dbc layouts) and HMAC authenticator give the same bytes."""
import ctypes
import random

import pytest

from orchestrator import _clib
from orchestrator.can.auth import FrameAuthenticator
from orchestrator.can.codec import codec_for
from orchestrator.can.dbc import EXTENDED_FLAG, MessageSpec

LIB = _clib.lsbus_library()
pytestmark = pytest.mark.skipif(LIB is None, reason="native library not built (make native)")


def c_frame(counts, fd, sample, key=None, id32=0):
    out = ctypes.create_string_buffer(64)
    arr = (ctypes.c_int32 * len(counts))(*counts)
    n = LIB.enc_frame_encode(arr, len(counts), int(fd), sample, key, len(key or b""), id32, out)
    assert n > 0
    return out.raw[:n]


@pytest.mark.parametrize("fd,joints,authenticated", [(False, 1, False), (False, 2, False), (True, 4, False),
                                                     (True, 7, False), (True, 7, True)])
def test_same_bytes_as_the_can_codec(fd, joints, authenticated):
    rng = random.Random(joints)
    extended = authenticated
    spec = MessageSpec("Enc", 0x111 if fd else 0x101, fd, (1.0,) * joints, extended=extended,
                       authenticated=authenticated)
    codec = codec_for(spec)
    key = bytes(range(1, 17)) if authenticated else None
    auth = FrameAuthenticator(key, spec.frame_id, extended) if key else None
    limit = codec.count_max
    for sample in (0, 1, 255, 256, 70000):
        counts = [rng.randint(-limit, limit) for _ in range(joints)]
        if sample == 256:
            counts[0] = -limit - 1 if fd else limit + 5    # the sentinel in both (an Int32 input for FD)
        expected, _ = codec.encode(counts, sample & 0xFF, authenticator=auth, freshness=sample)
        got = c_frame(counts, fd, sample, key, spec.frame_id | (EXTENDED_FLAG if extended else 0))
        assert got == expected
        if sample != 256:
            assert codec.decode(got).counts == tuple(counts)
            if auth:
                assert auth.verify(sample, got)
                assert LIB.enc_frame_verify(got, 64, key, len(key), spec.frame_id | EXTENDED_FLAG, sample) == 0
