/* FMI-LS-BUS 1.0 CAN bus operations: encode/decode of one operation (pure C: no malloc, no I/O, no FMI).
 *
 * Written from the text of the layered standard (docs/4_4_1_can.adoc and docs/4____network_abstraction.adoc,
 * modelica/fmi-ls-bus v1.0.0). Every operation is an 8-byte header (OP Code uint32, Length uint32 = length of
 * the whole operation, header included), then its arguments packed back to back, all little endian:
 *
 *   0x01 Format Error     DL u16, Data                                          Length = 10 + DL
 *   0x10 CAN Transmit     ID u32, Ide u8, Rtr u8, DL u16, Data (DL <= 8)        Length = 16 + DL
 *   0x11 CAN FD Transmit  ID u32, Ide u8, Brs u8, Esi u8, DL u16, Data          Length = 17 + DL
 *   0x12 CAN XL Transmit  ID u32, Ide u8, Sec u8, SDT u8, VCID u8, AF u32, DL u16, Data   Length = 22 + DL
 *   0x20 Confirm          ID u32                                                Length = 12
 *   0x30 Arbitration Lost ID u32                                                Length = 12
 *   0x31 Bus Error        ID u32, Error Code u8, Error Flag u8, Is Sender u8    Length = 15
 *   0x40 Configuration    Kind u8, then Baud Rate u32 (kinds 1..3)              Length = 13
 *                                   or Arbitration Lost Behavior u8 (kind 4)    Length = 10
 *   0x41 Status           Status u8                                             Length = 9
 *   0x42 Wakeup           -                                                     Length = 8
 *
 * Booleans are 0x00 / 0x01. A Tx_Data / Rx_Data binary holds zero or more operations back to back. See
 * src_c/lsbus/README.md for the contract. */
#ifndef LSBUS_OPS_H
#define LSBUS_OPS_H
#include <stddef.h>
#include <stdint.h>

/* Exported from the native library (Makefile: -DLSBUS_API=...), hidden inside an FMU. */
#ifndef LSBUS_API
#define LSBUS_API
#endif

#define LSBUS_HEADER_SIZE 8u

enum lsbus_op_code {
    LSBUS_OP_FORMAT_ERROR = 0x01,
    LSBUS_OP_CAN_TRANSMIT = 0x10,
    LSBUS_OP_CAN_FD_TRANSMIT = 0x11,
    LSBUS_OP_CAN_XL_TRANSMIT = 0x12,
    LSBUS_OP_CONFIRM = 0x20,
    LSBUS_OP_ARBITRATION_LOST = 0x30,
    LSBUS_OP_BUS_ERROR = 0x31,
    LSBUS_OP_CONFIGURATION = 0x40,
    LSBUS_OP_STATUS = 0x41,
    LSBUS_OP_WAKEUP = 0x42
};

enum lsbus_error_code { LSBUS_BIT_ERROR = 1, LSBUS_BIT_STUFFING_ERROR = 2, LSBUS_FORM_ERROR = 3,
                        LSBUS_CRC_ERROR = 4, LSBUS_ACK_ERROR = 5, LSBUS_BROKEN_ERROR_FRAME = 6 };
enum lsbus_error_flag { LSBUS_PRIMARY_ERROR_FLAG = 1, LSBUS_SECONDARY_ERROR_FLAG = 2 };
enum lsbus_config_kind { LSBUS_CAN_BAUDRATE = 1, LSBUS_CAN_FD_BAUDRATE = 2, LSBUS_CAN_XL_BAUDRATE = 3,
                         LSBUS_ARBITRATION_LOST_BEHAVIOR = 4 };
enum lsbus_arbitration_lost_behavior { LSBUS_BUFFER_AND_RETRANSMIT = 1, LSBUS_DISCARD_AND_NOTIFY = 2 };
enum lsbus_status_kind { LSBUS_ERROR_ACTIVE = 1, LSBUS_ERROR_PASSIVE = 2, LSBUS_BUS_OFF = 3 };

/* Result codes (0 = success, negative = refusal; lsbus_strerror names each). */
enum lsbus_result {
    LSBUS_OK = 0,
    LSBUS_E_SHORT_HEADER = -1,   /* fewer than 8 bytes left where a header starts */
    LSBUS_E_PAST_END = -2,       /* Length < 8 or the operation runs past the end of the buffer */
    LSBUS_E_UNKNOWN_OP = -3,     /* OP code not one of the table above */
    LSBUS_E_BAD_LENGTH = -4,     /* Length does not match the operation's layout (or its DL) */
    LSBUS_E_BAD_VALUE = -5,      /* a boolean not 0/1, an enum value outside its table, an id out of range,
                                    a data length the format does not have */
    LSBUS_E_NO_SPACE = -6,       /* encode: the output buffer is too small */
    LSBUS_E_ARGUMENT = -7        /* a NULL pointer or an argument the API does not accept */
};

/* One decoded (or to-be-encoded) operation; only the fields of `op` are meaningful. */
typedef struct {
    uint32_t op;                 /* enum lsbus_op_code */
    uint32_t id;                 /* Transmit, Confirm, Arbitration Lost, Bus Error */
    uint8_t ide, rtr;            /* CAN Transmit (ide also FD, XL) */
    uint8_t brs, esi;            /* CAN FD Transmit */
    uint8_t sec, sdt, vcid;      /* CAN XL Transmit */
    uint32_t af;                 /* CAN XL Transmit */
    uint16_t data_length;        /* Transmit, Format Error: bytes of data */
    uint32_t data_offset;        /* decode: offset of the data in the buffer (for ctypes) */
    const uint8_t *data;         /* decode: points into the buffer; encode: the caller's bytes */
    uint8_t error_code, error_flag, is_sender;   /* Bus Error */
    uint8_t config_kind;         /* Configuration: enum lsbus_config_kind */
    uint32_t baud_rate;          /* Configuration kinds 1..3, bit/s */
    uint8_t arbitration_lost_behavior;           /* Configuration kind 4 */
    uint8_t status;              /* Status: enum lsbus_status_kind */
} lsbus_op;

/* Bytes the encoding of `op` takes (0 if op->op is unknown). */
LSBUS_API uint32_t lsbus_encoded_size(const lsbus_op *op);

/* Writes `op` at buf[0..]; *written = its Length. Checks what decode checks (so decode(encode(x)) == x). */
LSBUS_API int lsbus_encode(const lsbus_op *op, uint8_t *buf, size_t capacity, size_t *written);

/* Decodes the operation at buf[offset]; *next = offset after it. On refusal *next is left unchanged and *op
 * holds the OP code and Length read so far (op->op, op->data_length = 0). */
LSBUS_API int lsbus_decode(const uint8_t *buf, size_t length, size_t offset, lsbus_op *op, size_t *next);

/* Writes a Format Error operation carrying `bad` (the whole corrupt operation, truncated to fit). */
LSBUS_API int lsbus_encode_format_error(const uint8_t *bad, size_t bad_length, uint8_t *buf, size_t capacity,
                              size_t *written);

/* The CAN FD data lengths: 0..8, 12, 16, 20, 24, 32, 48, 64. */
LSBUS_API int lsbus_is_fd_length(uint32_t length);

/* sizeof(lsbus_op), for ctypes. */
LSBUS_API size_t lsbus_op_sizeof(void);

/* A short English description of a result code (static string). */
LSBUS_API const char *lsbus_strerror(int result);

#endif
