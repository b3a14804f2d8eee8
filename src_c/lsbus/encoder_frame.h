/* The encoder frame of orchestrator/can/encoders.dbc (pure C: no malloc, no I/O, no FMI):
 *   bytes 0..      joint counts, little-endian two's complement: classic CAN (8 bytes) 2 x 24 bit,
 *                  CAN FD (64 bytes) up to 15 x 32 bit (14 when authenticated);
 *   bytes 56..59   authenticated FD frames: MAC = HMAC-SHA256(key, id32 || freshness || bytes 0..55)[:4]
 *                  (id32: identifier, bit 31 set for 29 bits; freshness: the full sample index, uint64 LE);
 *   byte  L-2      sequence counter (sample index mod 256); byte L-1 CRC-8 SAE J1850 over bytes 0..L-2.
 * A count outside the width's range is sent as the sentinel -2^(bits-1) (counted as saturated). */
#ifndef LSBUS_ENCODER_FRAME_H
#define LSBUS_ENCODER_FRAME_H
#include <stddef.h>
#include <stdint.h>

#ifndef LSBUS_API
#define LSBUS_API
#endif

#define ENC_CLASSIC_BYTES 8
#define ENC_FD_BYTES 64
#define ENC_MAC_BYTE 56
#define ENC_MAC_BYTES 4
#define ENC_EXTENDED_FLAG 0x80000000u

enum enc_frame_result { ENC_OK = 0, ENC_E_LENGTH = -1, ENC_E_CRC = -2, ENC_E_SATURATED = -3, ENC_E_MAC = -4,
                        ENC_E_ARGUMENT = -5 };

/* Joints a frame holds: 2 classic, 15 FD, 14 FD authenticated. */
LSBUS_API int enc_frame_capacity(int fd, int authenticated);

/* CRC-8 SAE J1850: poly 0x1D, init 0xFF, xorout 0xFF (check "123456789" = 0x4B). */
LSBUS_API uint8_t enc_crc8(const uint8_t *data, size_t length);

/* Writes a whole frame into out (8 or 64 bytes); key NULL: not authenticated. Returns its length or
 * ENC_E_ARGUMENT (n outside 1..capacity, key shorter than 16 bytes on a classic frame). */
LSBUS_API int enc_frame_encode(const int32_t *counts, int n, int fd, uint64_t sample, const uint8_t *key,
                               size_t key_length, uint32_t id32, uint8_t *out);

/* Checks length, CRC and (key given) the MAC with freshness `sample`; writes n counts and the sequence byte.
 * ENC_E_SATURATED: a count is the sentinel (the counts are written anyway). */
LSBUS_API int enc_frame_decode(const uint8_t *frame, size_t length, int fd, int n, int32_t *counts, uint8_t *seq);
LSBUS_API int enc_frame_verify(const uint8_t *frame, size_t length, const uint8_t *key, size_t key_length,
                               uint32_t id32, uint64_t sample);

/* SHA-256 (FIPS 180-4) and HMAC-SHA256 (RFC 2104) of a message given in up to two parts. */
LSBUS_API void enc_sha256(const uint8_t *a, size_t na, const uint8_t *b, size_t nb, uint8_t digest[32]);
LSBUS_API void enc_hmac_sha256(const uint8_t *key, size_t key_length, const uint8_t *a, size_t na,
                               const uint8_t *b, size_t nb, uint8_t mac[32]);
#endif
