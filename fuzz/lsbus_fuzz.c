/* libFuzzer harness of the FMI-LS-BUS operation codec (src_c/lsbus/lsbus_ops.c), on a Tx_Data / Rx_Data buffer:
 * operations decoded back to back from the input. Checked for every input (abort on a violation):
 * - an accepted operation re-encodes to exactly its bytes: the codec accepts only canonical values (booleans 0/1,
 *   enums in their tables, Length fixed by the layout and DL), so the standard's encoding of a decoded operation
 *   is unique; lsbus_encoded_size gives that Length, and decoding the re-encoding gives the same fields;
 * - a refusal is a known result code with a message (short header exactly when fewer than 8 bytes are left),
 *   leaves *next unchanged, and its bytes travel in a Format
 *   Error operation (as a node answers a corrupt Rx_Data) that decodes back to the same (truncated) bytes;
 * - an encode into a buffer one byte short is refused with LSBUS_E_NO_SPACE, never written past.
 * ASan and UBSan (Makefile FUZZ_SAN) report any out-of-bounds read or undefined behaviour. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "lsbus_ops.h"

#define CHECK(c) do { if (!(c)) abort(); } while (0)

static int same_fields(const lsbus_op *a, const lsbus_op *b)
{
    return a->op == b->op && a->id == b->id && a->ide == b->ide && a->rtr == b->rtr && a->brs == b->brs &&
           a->esi == b->esi && a->sec == b->sec && a->sdt == b->sdt && a->vcid == b->vcid && a->af == b->af &&
           a->data_length == b->data_length &&
           (a->data_length == 0 || memcmp(a->data, b->data, a->data_length) == 0) &&
           a->error_code == b->error_code && a->error_flag == b->error_flag && a->is_sender == b->is_sender &&
           a->config_kind == b->config_kind && a->baud_rate == b->baud_rate &&
           a->arbitration_lost_behavior == b->arbitration_lost_behavior && a->status == b->status;
}

static void refused(const uint8_t *data, size_t size, size_t offset, int result, size_t next)
{
    static uint8_t out[512];
    size_t written = 0, again = 0;
    lsbus_op op;
    const char *message = lsbus_strerror(result);
    CHECK(result >= LSBUS_E_ARGUMENT && result <= LSBUS_E_SHORT_HEADER);
    CHECK(message && message[0]);
    CHECK((size - offset < LSBUS_HEADER_SIZE) == (result == LSBUS_E_SHORT_HEADER));
    CHECK(next == (size_t)-1);                       /* left unchanged */
    CHECK(lsbus_encode_format_error(data + offset, size - offset, out, sizeof out, &written) == LSBUS_OK);
    memset(&op, 0, sizeof op);
    CHECK(lsbus_decode(out, written, 0, &op, &again) == LSBUS_OK && again == written);
    CHECK(op.op == LSBUS_OP_FORMAT_ERROR && op.data_length <= size - offset);
    CHECK(op.data_length == 0 || memcmp(op.data, data + offset, op.data_length) == 0);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static uint8_t out[65536 + 64];
    size_t offset = 0;
    while (offset < size) {
        lsbus_op op, back;
        size_t next = (size_t)-1, written = 0, again = 0, length;
        int result;
        memset(&op, 0, sizeof op);
        result = lsbus_decode(data, size, offset, &op, &next);
        if (result != LSBUS_OK) {
            refused(data, size, offset, result, next);
            return 0;
        }
        CHECK(next > offset && next <= size);
        length = next - offset;
        CHECK(lsbus_encoded_size(&op) == length);
        CHECK(lsbus_encode(&op, out, sizeof out, &written) == LSBUS_OK && written == length);
        CHECK(memcmp(out, data + offset, length) == 0);            /* canonical: the same bytes */
        written = 0;
        CHECK(lsbus_encode(&op, out, length - 1, &written) == LSBUS_E_NO_SPACE);
        memset(&back, 0, sizeof back);
        CHECK(lsbus_encode(&op, out, sizeof out, &written) == LSBUS_OK);
        CHECK(lsbus_decode(out, written, 0, &back, &again) == LSBUS_OK && again == written);
        CHECK(same_fields(&op, &back));
        offset = next;
    }
    return 0;
}
