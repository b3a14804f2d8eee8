/* The encoder frame (src_c/lsbus/encoder_frame.c): SHA-256 / HMAC-SHA256 against FIPS 180-4 and RFC 4231 test
 * vectors, the CRC-8 SAE J1850 check value, frame layout written out by hand from encoders.dbc. */
#include <stdlib.h>
#include <string.h>

#include "lsbus/encoder_frame.h"
#include "unit.h"

static int hex_equal(const uint8_t *got, const char *hex, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) {
        unsigned v;
        char pair[3] = {hex[2 * i], hex[2 * i + 1], 0};
        v = (unsigned)strtoul(pair, NULL, 16);
        if (got[i] != v) return 0;
    }
    return 1;
}

int main(void) {
    uint8_t digest[32], frame[64], seq;
    int32_t counts[15];
    uint8_t key[20];
    /* FIPS 180-4 examples: "abc", and the 448-bit message (two blocks) */
    enc_sha256((const uint8_t *)"abc", 3, NULL, 0, digest);
    CHECK(hex_equal(digest, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad", 32));
    enc_sha256((const uint8_t *)"abcdbcdecdefdefgefghfghighij", 28, (const uint8_t *)"hijkijkljklmklmnlmnomnopnopq", 28,
               digest);
    CHECK(hex_equal(digest, "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1", 32));
    /* RFC 4231 test case 1: key 0x0b x 20, "Hi There" */
    memset(key, 0x0b, sizeof key);
    enc_hmac_sha256(key, sizeof key, (const uint8_t *)"Hi ", 3, (const uint8_t *)"There", 5, digest);
    CHECK(hex_equal(digest, "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7", 32));
    /* RFC 4231 test case 2: key "Jefe", "what do ya want for nothing?" */
    enc_hmac_sha256((const uint8_t *)"Jefe", 4, (const uint8_t *)"what do ya want ", 16,
                    (const uint8_t *)"for nothing?", 12, digest);
    CHECK(hex_equal(digest, "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843", 32));
    /* CRC-8 SAE J1850 check value */
    CHECK(enc_crc8((const uint8_t *)"123456789", 9) == 0x4B);

    /* classic: 2 x 24-bit counts, bytes 6 = seq, 7 = CRC over 0..6 */
    counts[0] = 10000; counts[1] = -10000;
    CHECK(enc_frame_encode(counts, 2, 0, 0x1FF, NULL, 0, 0x101, frame) == 8);
    CHECK(frame[0] == 0x10 && frame[1] == 0x27 && frame[2] == 0x00);          /* 10000 = 0x002710 */
    CHECK(frame[3] == 0xF0 && frame[4] == 0xD8 && frame[5] == 0xFF);          /* -10000 = 0xFFD8F0 */
    CHECK(frame[6] == 0xFF && frame[7] == enc_crc8(frame, 7));
    CHECK(enc_frame_decode(frame, 8, 0, 2, counts, &seq) == ENC_OK && counts[0] == 10000 && counts[1] == -10000 &&
          seq == 0xFF);
    frame[2] ^= 1;
    CHECK(enc_frame_decode(frame, 8, 0, 2, counts, &seq) == ENC_E_CRC);
    CHECK(enc_frame_decode(frame, 7, 0, 2, counts, &seq) == ENC_E_LENGTH);
    /* out of the 24-bit range: the sentinel -2^23 */
    counts[0] = 8388608; counts[1] = -8388607;
    CHECK(enc_frame_encode(counts, 2, 0, 0, NULL, 0, 0x101, frame) == 8);
    CHECK(frame[0] == 0x00 && frame[1] == 0x00 && frame[2] == 0x80);
    CHECK(enc_frame_decode(frame, 8, 0, 2, counts, &seq) == ENC_E_SATURATED && counts[1] == -8388607);
    CHECK(enc_frame_encode(counts, 3, 0, 0, NULL, 0, 0x101, frame) == ENC_E_ARGUMENT);
    /* FD: 32-bit counts, bytes 62 = seq, 63 = CRC; authenticated: MAC at 56..59 changes with the freshness */
    {
        uint8_t other[64], k16[16];
        int i;
        for (i = 0; i < 7; i++) counts[i] = (i + 1) * 1000 - 3500;
        memset(k16, 0x42, sizeof k16);
        CHECK(enc_frame_encode(counts, 7, 1, 300, k16, 16, 0x111, frame) == 64);
        CHECK(frame[62] == (300 & 0xFF) && frame[63] == enc_crc8(frame, 63));
        CHECK(frame[0] == (uint8_t)(-2500 & 0xFF) && frame[3] == 0xFF);
        CHECK(enc_frame_verify(frame, 64, k16, 16, 0x111, 300) == ENC_OK);
        CHECK(enc_frame_verify(frame, 64, k16, 16, 0x111, 300 + 256) == ENC_E_MAC);   /* a replay a window later */
        CHECK(enc_frame_verify(frame, 64, k16, 16, 0x111 | ENC_EXTENDED_FLAG, 300) == ENC_E_MAC);
        CHECK(enc_frame_encode(counts, 7, 1, 300, NULL, 0, 0x111, other) == 64);
        CHECK(memcmp(other, frame, 56) == 0 && memcmp(other + 56, frame + 56, 4) != 0);
        CHECK(enc_frame_encode(counts, 7, 0, 300, k16, 16, 0x111, other) == ENC_E_ARGUMENT);   /* MAC: FD only */
        CHECK(enc_frame_decode(frame, 64, 1, 7, counts, &seq) == ENC_OK && counts[6] == 3500);
    }
    return UNIT_DONE();
}
