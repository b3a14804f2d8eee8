/* The authentication key of the LS-BUS nodes, as orchestrator/can/auth.py reads it: the environment variable
 * ROBOSYNC_CAN_KEY (hex digits), else the file named by ROBOSYNC_CAN_KEY_FILE (hex text, or raw bytes),
 * at least 16 bytes (longer keys: up to 64 bytes are kept). */
#ifndef LSBUS_KEY_H
#define LSBUS_KEY_H
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define LSBUS_KEY_MAX 64
#define LSBUS_KEY_MIN 16

static int hex_value(int c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

/* Hex digits (surrounding white space ignored) -> bytes; -1 if not an even number of hex digits. */
static int parse_hex(const char *text, size_t n, uint8_t *out, size_t capacity)
{
    size_t i, m = 0;
    while (n && isspace((unsigned char)text[n - 1])) n--;
    while (n && isspace((unsigned char)*text)) { text++; n--; }
    if (n == 0 || n % 2) return -1;
    for (i = 0; i < n; i += 2) {
        int hi = hex_value((unsigned char)text[i]), lo = hex_value((unsigned char)text[i + 1]);
        if (hi < 0 || lo < 0) return -1;
        if (m < capacity) out[m] = (uint8_t)(hi * 16 + lo);
        m++;
    }
    return (int)(m < capacity ? m : capacity);
}

/* Loads the key; returns its length, or 0 with `why` filled. */
static size_t lsbus_load_key(uint8_t *key, char *why, size_t why_size)
{
    const char *env = getenv("ROBOSYNC_CAN_KEY"), *file = getenv("ROBOSYNC_CAN_KEY_FILE");
    int n;
    if (env) {
        n = parse_hex(env, strlen(env), key, LSBUS_KEY_MAX);
        if (n < LSBUS_KEY_MIN) {
            snprintf(why, why_size, "ROBOSYNC_CAN_KEY must hold at least %d key bytes as hex digits", LSBUS_KEY_MIN);
            return 0;
        }
        return (size_t)n;
    }
    if (file) {
        char text[2 * LSBUS_KEY_MAX + 64];
        size_t got;
        FILE *f = fopen(file, "rb");
        if (!f) {
            snprintf(why, why_size, "cannot read the key file %s (ROBOSYNC_CAN_KEY_FILE)", file);
            return 0;
        }
        got = fread(text, 1, sizeof text, f);
        fclose(f);
        n = parse_hex(text, got, key, LSBUS_KEY_MAX);
        if (n < 0) {                       /* raw bytes */
            n = (int)(got < LSBUS_KEY_MAX ? got : LSBUS_KEY_MAX);
            memcpy(key, text, (size_t)n);
        }
        if (n < LSBUS_KEY_MIN) {
            snprintf(why, why_size, "key file %s holds %d key bytes, at least %d are needed", file, n, LSBUS_KEY_MIN);
            return 0;
        }
        return (size_t)n;
    }
    snprintf(why, why_size, "auth = true needs the key: set ROBOSYNC_CAN_KEY (hex) or ROBOSYNC_CAN_KEY_FILE");
    return 0;
}
#endif
