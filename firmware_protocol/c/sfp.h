/**
 * @file sfp.h
 * @author Sensor Fusion Studio
 * @brief The studio's native wire protocol (SFP) for firmware: encode packets into
 * COBS frames with a CRC-16/CCITT-FALSE, and deframe the packets the studio sends back.
 *
 * C99, no malloc, no global state: every function writes into a buffer the caller owns
 * and returns the number of bytes written (0 when the buffer is too small).
 * Frame on the wire: COBS( id u8 | payload | crc16 LE over id + payload ) 0x00.
 * Multi-byte fields are little-endian whatever the MCU; `float` must be IEEE-754 binary32.
 * The packet structs and one SfpEncode<Packet>() per packet are in sfp_packets.h,
 * generated from firmware_protocol/native/spec.py.
 */

#ifndef SFP_H
#define SFP_H

//------------------------------------------------------------------------------
// Includes

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

//------------------------------------------------------------------------------
// Definitions

/** @brief Longest payload in bytes. */
#define SFP_MAX_PAYLOAD_LEN (255u)

/** @brief Longest body: id + payload + CRC. */
#define SFP_MAX_BODY_LEN (1u + SFP_MAX_PAYLOAD_LEN + 2u)

/** @brief Longest COBS encoding of a body, without the 0x00 delimiter (260). */
#define SFP_MAX_ENCODED_LEN (SFP_MAX_BODY_LEN + 1u + SFP_MAX_BODY_LEN / 254u)

/** @brief Longest frame on the wire, delimiter included (261): a buffer this size always fits. */
#define SFP_MAX_FRAME_LEN (SFP_MAX_ENCODED_LEN + 1u)

/** @brief Worst-case frame length (delimiter included) for a payload of n bytes. */
#define SFP_FRAME_LEN_FOR_PAYLOAD(n) ((n) + 3u + 1u + ((n) + 3u) / 254u + 1u)

/**
 * @brief Streaming frame writer: CRC and COBS are computed as the payload bytes are put,
 * so no payload buffer is needed. Use SfpWriterBegin(), SfpWriterPut*(), SfpWriterEnd().
 */
typedef struct {
    uint8_t *frame;     /* caller's buffer */
    size_t cap;         /* its size in bytes */
    size_t len;         /* bytes written so far, the pending code byte included */
    size_t code_pos;    /* index of the pending COBS code byte */
    uint8_t code;       /* distance from code_pos to the next zero, so far */
    uint16_t crc;       /* CRC-16/CCITT-FALSE over id + payload so far */
    size_t payload_len; /* payload bytes put so far */
    bool overflow;      /* the frame did not fit (buffer or SFP_MAX_PAYLOAD_LEN) */
} SfpWriter;

/** @brief A frame received by SfpDeframerPush(): valid until the next push. */
typedef struct {
    uint8_t id;             /* packet id (SFP_*_ID) */
    const uint8_t *payload; /* payload bytes, inside the deframer's buffer */
    size_t payload_len;     /* payload length in bytes */
} SfpFrame;

/** @brief Incremental deframer for bytes from the studio (one per link, owned by the caller). */
typedef struct {
    uint8_t buf[SFP_MAX_ENCODED_LEN]; /* encoded bytes since the last delimiter, decoded in place */
    size_t len;                       /* bytes in buf */
    bool overflow;                    /* current frame is too long; dropped at the next 0x00 */
    uint32_t frames;                  /* good frames */
    uint32_t crc_errors;              /* frames with a bad CRC */
    uint32_t cobs_errors;             /* frames with invalid COBS or shorter than id + CRC */
    uint32_t oversize;                /* frames longer than SFP_MAX_ENCODED_LEN */
} SfpDeframer;

//------------------------------------------------------------------------------
// Function declarations

/**
 * @brief CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF). Bitwise: no table, small flash.
 * @param crc 0xFFFF to start, or a previous result to continue.
 * @param data Bytes.
 * @param len Number of bytes.
 * @return The CRC; SfpCrc16(0xFFFF, "123456789", 9) == 0x29B1.
 */
uint16_t SfpCrc16(uint16_t crc, const uint8_t *data, size_t len);

/**
 * @brief COBS-encode data (no delimiter appended).
 * @param data Bytes to encode.
 * @param len Number of bytes.
 * @param out Output buffer; len + 1 + len / 254 bytes always suffice.
 * @param out_cap Size of out.
 * @return Encoded length, or 0 when out is too small.
 */
size_t SfpCobsEncode(const uint8_t *data, size_t len, uint8_t *out, size_t out_cap);

/**
 * @brief COBS-decode one frame (without its delimiter). out may equal in (in place).
 * @param in Encoded bytes.
 * @param in_len Number of encoded bytes.
 * @param out Output buffer (in_len bytes always suffice).
 * @param out_cap Size of out.
 * @param out_len Decoded length, written on success.
 * @return true when in is valid COBS and fits in out.
 */
bool SfpCobsDecode(const uint8_t *in, size_t in_len, uint8_t *out, size_t out_cap, size_t *out_len);

/**
 * @brief Start a frame for packet id in the caller's buffer.
 * @param w Writer state (caller-owned).
 * @param id Packet id.
 * @param frame Output buffer; SFP_MAX_FRAME_LEN bytes always suffice.
 * @param frame_cap Size of frame.
 */
void SfpWriterBegin(SfpWriter *w, uint8_t id, uint8_t *frame, size_t frame_cap);

/** @brief Put one payload byte. */
void SfpWriterPutByte(SfpWriter *w, uint8_t byte);
/** @brief Put a uint16_t, little-endian. */
void SfpWriterPutU16(SfpWriter *w, uint16_t value);
/** @brief Put an int16_t, little-endian two's complement. */
void SfpWriterPutI16(SfpWriter *w, int16_t value);
/** @brief Put a uint32_t, little-endian. */
void SfpWriterPutU32(SfpWriter *w, uint32_t value);
/** @brief Put an int32_t, little-endian two's complement. */
void SfpWriterPutI32(SfpWriter *w, int32_t value);
/** @brief Put a float as IEEE-754 binary32, little-endian. */
void SfpWriterPutF32(SfpWriter *w, float value);
/** @brief Put a fixed char[n] field: the string up to its NUL, then NUL padding to n bytes. */
void SfpWriterPutChars(SfpWriter *w, const char *text, size_t n);
/** @brief Put a text tail: the string up to its NUL or max bytes, whichever comes first (no NUL sent). */
void SfpWriterPutText(SfpWriter *w, const char *text, size_t max);

/**
 * @brief Finish the frame: CRC, last COBS code, 0x00 delimiter.
 * @param w Writer state.
 * @return Frame length in bytes (delimiter included), or 0 when it did not fit.
 */
size_t SfpWriterEnd(SfpWriter *w);

/**
 * @brief Encode a frame from a ready payload (for packets built by hand).
 * @param id Packet id.
 * @param payload Payload bytes.
 * @param payload_len At most SFP_MAX_PAYLOAD_LEN.
 * @param frame Output buffer.
 * @param frame_cap Size of frame.
 * @return Frame length (delimiter included), or 0 when it did not fit.
 */
size_t SfpEncodeFrame(uint8_t id, const uint8_t *payload, size_t payload_len, uint8_t *frame, size_t frame_cap);

/** @brief Reset a deframer (counters included). */
void SfpDeframerInit(SfpDeframer *d);

/**
 * @brief Feed one received byte.
 * @param d Deframer state.
 * @param byte The byte.
 * @param frame Filled when a frame with a good CRC completes.
 * @return true when frame holds a new frame. Bad frames are counted and dropped.
 */
bool SfpDeframerPush(SfpDeframer *d, uint8_t byte, SfpFrame *frame);

//------------------------------------------------------------------------------
// Inline functions: little-endian readers for the generated decoders

static inline uint16_t SfpGetU16(const uint8_t *p) {
    return (uint16_t) ((uint16_t) p[0] | (uint16_t) ((uint16_t) p[1] << 8));
}

static inline int16_t SfpGetI16(const uint8_t *p) {
    const uint16_t u = SfpGetU16(p);
    /* Two's complement by arithmetic: no implementation-defined conversions. */
    return (int16_t) ((int32_t) u - ((u & 0x8000u) ? 65536L : 0L));
}

static inline uint32_t SfpGetU32(const uint8_t *p) {
    return (uint32_t) p[0] | ((uint32_t) p[1] << 8) | ((uint32_t) p[2] << 16) | ((uint32_t) p[3] << 24);
}

static inline int32_t SfpGetI32(const uint8_t *p) {
    const uint32_t u = SfpGetU32(p);
    return (u & 0x80000000u) ? (int32_t) ((int64_t) u - 4294967296LL) : (int32_t) u;
}

static inline float SfpGetF32(const uint8_t *p) {
    const uint32_t u = SfpGetU32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static inline int8_t SfpGetI8(const uint8_t *p) {
    return (int8_t) ((int) p[0] - ((p[0] & 0x80u) ? 256 : 0));
}

#include "sfp_packets.h"

#endif

//------------------------------------------------------------------------------
// End of file
