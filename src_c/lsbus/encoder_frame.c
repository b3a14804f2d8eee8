/* Encoder frame codec, CRC-8 SAE J1850, SHA-256 and HMAC-SHA256 (see encoder_frame.h). */
#include "encoder_frame.h"

#include <string.h>

uint8_t enc_crc8(const uint8_t *data, size_t length) {
    /* four bits at a time: NIBBLE[n] is the register n << 4 shifted four times through the polynomial 0x1D */
    static const uint8_t NIBBLE[16] = {0x00, 0x1D, 0x3A, 0x27, 0x74, 0x69, 0x4E, 0x53,
                                       0xE8, 0xF5, 0xD2, 0xCF, 0x9C, 0x81, 0xA6, 0xBB};
    uint8_t crc = 0xFF;
    size_t i;
    for (i = 0; i < length; i++) {
        crc ^= data[i];
        crc = (uint8_t)((crc << 4) ^ NIBBLE[crc >> 4]);
        crc = (uint8_t)((crc << 4) ^ NIBBLE[crc >> 4]);
    }
    return (uint8_t)(crc ^ 0xFF);
}

int enc_frame_capacity(int fd, int authenticated) { return !fd ? 2 : authenticated ? 14 : 15; }

/* ---- SHA-256, FIPS 180-4 section 6.2 ---- */

static const uint32_t K256[64] = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
    0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
    0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
    0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
    0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};

#define ROTR(x, n) (((x) >> (n)) | ((x) << (32 - (n))))

static void sha256_block(uint32_t h[8], const uint8_t *p) {
    uint32_t w[64], a, b, c, d, e, f, g, hh, t1, t2;
    int i;
    for (i = 0; i < 16; i++)
        w[i] = ((uint32_t)p[4 * i] << 24) | ((uint32_t)p[4 * i + 1] << 16) | ((uint32_t)p[4 * i + 2] << 8) | p[4 * i + 3];
    for (i = 16; i < 64; i++) {
        uint32_t s0 = ROTR(w[i - 15], 7) ^ ROTR(w[i - 15], 18) ^ (w[i - 15] >> 3);
        uint32_t s1 = ROTR(w[i - 2], 17) ^ ROTR(w[i - 2], 19) ^ (w[i - 2] >> 10);
        w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    a = h[0]; b = h[1]; c = h[2]; d = h[3]; e = h[4]; f = h[5]; g = h[6]; hh = h[7];
    for (i = 0; i < 64; i++) {
        t1 = hh + (ROTR(e, 6) ^ ROTR(e, 11) ^ ROTR(e, 25)) + ((e & f) ^ (~e & g)) + K256[i] + w[i];
        t2 = (ROTR(a, 2) ^ ROTR(a, 13) ^ ROTR(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
        hh = g; g = f; f = e; e = d + t1; d = c; c = b; b = a; a = t1 + t2;
    }
    h[0] += a; h[1] += b; h[2] += c; h[3] += d; h[4] += e; h[5] += f; h[6] += g; h[7] += hh;
}

void enc_sha256(const uint8_t *a, size_t na, const uint8_t *b, size_t nb, uint8_t digest[32]) {
    uint32_t h[8] = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
    uint8_t block[64];
    size_t fill = 0, i, total = na + nb;
    uint64_t bits = (uint64_t)total * 8u;
    int part;
    for (part = 0; part < 2; part++) {
        const uint8_t *p = part ? b : a;
        size_t n = part ? nb : na;
        for (i = 0; i < n; i++) {
            block[fill++] = p[i];
            if (fill == 64) { sha256_block(h, block); fill = 0; }
        }
    }
    block[fill++] = 0x80;
    if (fill > 56) {
        memset(block + fill, 0, 64 - fill);
        sha256_block(h, block);
        fill = 0;
    }
    memset(block + fill, 0, 56 - fill);
    for (i = 0; i < 8; i++) block[56 + i] = (uint8_t)(bits >> (56 - 8 * i));
    sha256_block(h, block);
    for (i = 0; i < 8; i++) {
        digest[4 * i] = (uint8_t)(h[i] >> 24); digest[4 * i + 1] = (uint8_t)(h[i] >> 16);
        digest[4 * i + 2] = (uint8_t)(h[i] >> 8); digest[4 * i + 3] = (uint8_t)h[i];
    }
}

void enc_hmac_sha256(const uint8_t *key, size_t key_length, const uint8_t *a, size_t na, const uint8_t *b,
                     size_t nb, uint8_t mac[32]) {
    uint8_t k[64], pad[64 + 32], inner[32];
    size_t i;
    memset(k, 0, sizeof k);
    if (key_length > 64) enc_sha256(key, key_length, NULL, 0, k);
    else if (key_length) memcpy(k, key, key_length);
    /* inner = H((K ^ ipad) || a || b): hash the pad block and the message as one stream */
    {
        uint8_t ipad_msg[64 + 72];
        for (i = 0; i < 64; i++) ipad_msg[i] = (uint8_t)(k[i] ^ 0x36);
        if (na <= 72) {           /* the frame MACs: id32 + freshness (12 bytes), then the data */
            if (na) memcpy(ipad_msg + 64, a, na);
            enc_sha256(ipad_msg, 64 + na, b, nb, inner);
        } else {                  /* not used by the frames: longer first parts are not supported */
            memset(mac, 0, 32);
            return;
        }
    }
    for (i = 0; i < 64; i++) pad[i] = (uint8_t)(k[i] ^ 0x5c);
    memcpy(pad + 64, inner, 32);
    enc_sha256(pad, sizeof pad, NULL, 0, mac);
}

/* ---- the frame ---- */

static void put_le(uint8_t *p, uint32_t v, int bytes) {
    int i;
    for (i = 0; i < bytes; i++) p[i] = (uint8_t)(v >> (8 * i));
}

static int32_t get_le_signed(const uint8_t *p, int bytes) {
    uint32_t v = 0;
    int i;
    for (i = 0; i < bytes; i++) v |= (uint32_t)p[i] << (8 * i);
    if (bytes < 4 && (v & (1u << (8 * bytes - 1)))) v |= ~((1u << (8 * bytes)) - 1u);   /* sign extension */
    return (int32_t)v;
}

static void mac_of(const uint8_t *frame, const uint8_t *key, size_t key_length, uint32_t id32, uint64_t sample,
                   uint8_t out[32]) {
    uint8_t header[12];
    int i;
    put_le(header, id32, 4);
    for (i = 0; i < 8; i++) header[4 + i] = (uint8_t)(sample >> (8 * i));
    enc_hmac_sha256(key, key_length, header, sizeof header, frame, ENC_MAC_BYTE, out);
}

int enc_frame_encode(const int32_t *counts, int n, int fd, uint64_t sample, const uint8_t *key, size_t key_length,
                     uint32_t id32, uint8_t *out) {
    int length = fd ? ENC_FD_BYTES : ENC_CLASSIC_BYTES, bytes = fd ? 4 : 3, j;
    int32_t max = fd ? 2147483647 : 8388607;
    if (!counts || !out || n < 1 || n > enc_frame_capacity(fd, key != NULL) || (key && (!fd || key_length < 16)))
        return ENC_E_ARGUMENT;
    memset(out, 0, (size_t)length);
    for (j = 0; j < n; j++) {
        int32_t c = counts[j];
        if (c > max || c < -max) c = -max - 1;                 /* the sentinel */
        put_le(out + bytes * j, (uint32_t)c, bytes);
    }
    out[length - 2] = (uint8_t)(sample & 0xFFu);
    if (key) {
        uint8_t mac[32];
        mac_of(out, key, key_length, id32, sample, mac);
        memcpy(out + ENC_MAC_BYTE, mac, ENC_MAC_BYTES);
    }
    out[length - 1] = enc_crc8(out, (size_t)length - 1);
    return length;
}

int enc_frame_decode(const uint8_t *frame, size_t length, int fd, int n, int32_t *counts, uint8_t *seq) {
    int bytes = fd ? 4 : 3, j, saturated = 0;
    int32_t sentinel = fd ? (-2147483647 - 1) : -8388608;
    if (!frame || !counts || !seq || n < 1 || n > enc_frame_capacity(fd, 0)) return ENC_E_ARGUMENT;
    if (length != (size_t)(fd ? ENC_FD_BYTES : ENC_CLASSIC_BYTES)) return ENC_E_LENGTH;
    if (enc_crc8(frame, length - 1) != frame[length - 1]) return ENC_E_CRC;
    for (j = 0; j < n; j++) {
        counts[j] = get_le_signed(frame + bytes * j, bytes);
        if (counts[j] == sentinel) saturated = 1;
    }
    *seq = frame[length - 2];
    return saturated ? ENC_E_SATURATED : ENC_OK;
}

int enc_frame_verify(const uint8_t *frame, size_t length, const uint8_t *key, size_t key_length, uint32_t id32,
                     uint64_t sample) {
    uint8_t mac[32];
    int i, diff = 0;
    if (!frame || !key || length != ENC_FD_BYTES) return ENC_E_ARGUMENT;
    mac_of(frame, key, key_length, id32, sample, mac);
    for (i = 0; i < ENC_MAC_BYTES; i++) diff |= mac[i] ^ frame[ENC_MAC_BYTE + i];
    return diff ? ENC_E_MAC : ENC_OK;
}
