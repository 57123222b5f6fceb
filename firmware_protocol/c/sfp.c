/**
 * @file sfp.c
 * @author Sensor Fusion Studio
 * @brief The studio's native wire protocol (SFP): CRC, COBS, the streaming frame writer and
 * the deframer. Hand-written; the per-packet code is generated into sfp_packets.h.
 */

//------------------------------------------------------------------------------
// Includes

#include "sfp.h"

//------------------------------------------------------------------------------
// Function declarations

static void CobsPut(SfpWriter *const w, const uint8_t byte);
static void CobsCloseBlock(SfpWriter *const w);

//------------------------------------------------------------------------------
// Functions

uint16_t SfpCrc16(uint16_t crc, const uint8_t *data, size_t len) {
    size_t i;
    for (i = 0; i < len; i++) {
        int bit;
        crc ^= (uint16_t) ((uint16_t) data[i] << 8);
        for (bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000u) ? (uint16_t) ((uint16_t) (crc << 1) ^ 0x1021u) : (uint16_t) (crc << 1);
        }
    }
    return crc;
}

/* A zero byte closes the pending block; a block of 254 data bytes closes itself with code 0xFF. */
static void CobsPut(SfpWriter *const w, const uint8_t byte) {
    if (w->overflow) {
        return;
    }
    if (byte == 0u) {
        CobsCloseBlock(w);
        return;
    }
    if (w->len >= w->cap) {
        w->overflow = true;
        return;
    }
    w->frame[w->len++] = byte;
    w->code++;
    if (w->code == 0xFFu) {
        CobsCloseBlock(w);
    }
}

static void CobsCloseBlock(SfpWriter *const w) {
    if (w->overflow) {
        return;
    }
    w->frame[w->code_pos] = w->code;
    if (w->len >= w->cap) {
        w->overflow = true;
        return;
    }
    w->code_pos = w->len++;
    w->code = 1u;
}

static void CobsBegin(SfpWriter *const w, uint8_t *frame, size_t frame_cap) {
    w->frame = frame;
    w->cap = frame_cap;
    w->code_pos = 0u;
    w->len = 1u;
    w->code = 1u;
    w->crc = 0xFFFFu;
    w->payload_len = 0u;
    w->overflow = (frame == NULL) || (frame_cap < 1u);
}

size_t SfpCobsEncode(const uint8_t *data, size_t len, uint8_t *out, size_t out_cap) {
    SfpWriter w;
    size_t i;
    CobsBegin(&w, out, out_cap);
    for (i = 0; i < len; i++) {
        CobsPut(&w, data[i]);
    }
    if (w.overflow) {
        return 0u;
    }
    w.frame[w.code_pos] = w.code;
    return w.len;
}

bool SfpCobsDecode(const uint8_t *in, size_t in_len, uint8_t *out, size_t out_cap, size_t *out_len) {
    size_t i = 0u;
    size_t o = 0u;
    if (in_len == 0u) {
        return false;
    }
    while (i < in_len) {
        const uint8_t code = in[i];
        size_t k;
        if ((code == 0u) || ((i + code) > in_len)) {
            return false;
        }
        /* Reading runs ahead of writing, so decoding in place (out == in) is safe. */
        for (k = 1u; k < code; k++) {
            if ((in[i + k] == 0u) || (o >= out_cap)) {
                return false;
            }
            out[o++] = in[i + k];
        }
        i += code;
        if ((code != 0xFFu) && (i < in_len)) {
            if (o >= out_cap) {
                return false;
            }
            out[o++] = 0u;
        }
    }
    *out_len = o;
    return true;
}

void SfpWriterBegin(SfpWriter *w, uint8_t id, uint8_t *frame, size_t frame_cap) {
    CobsBegin(w, frame, frame_cap);
    w->crc = SfpCrc16(0xFFFFu, &id, 1u);
    CobsPut(w, id);
}

void SfpWriterPutByte(SfpWriter *w, uint8_t byte) {
    if (w->payload_len >= SFP_MAX_PAYLOAD_LEN) {
        w->overflow = true;
        return;
    }
    w->payload_len++;
    w->crc = SfpCrc16(w->crc, &byte, 1u);
    CobsPut(w, byte);
}

void SfpWriterPutU16(SfpWriter *w, uint16_t value) {
    SfpWriterPutByte(w, (uint8_t) (value & 0xFFu));
    SfpWriterPutByte(w, (uint8_t) (value >> 8));
}

void SfpWriterPutI16(SfpWriter *w, int16_t value) {
    SfpWriterPutU16(w, (uint16_t) value);
}

void SfpWriterPutU32(SfpWriter *w, uint32_t value) {
    SfpWriterPutByte(w, (uint8_t) (value & 0xFFu));
    SfpWriterPutByte(w, (uint8_t) ((value >> 8) & 0xFFu));
    SfpWriterPutByte(w, (uint8_t) ((value >> 16) & 0xFFu));
    SfpWriterPutByte(w, (uint8_t) (value >> 24));
}

void SfpWriterPutI32(SfpWriter *w, int32_t value) {
    SfpWriterPutU32(w, (uint32_t) value);
}

void SfpWriterPutF32(SfpWriter *w, float value) {
    uint32_t u;
    memcpy(&u, &value, sizeof u);
    SfpWriterPutU32(w, u);
}

void SfpWriterPutChars(SfpWriter *w, const char *text, size_t n) {
    size_t i;
    bool ended = (text == NULL);
    for (i = 0; i < n; i++) {
        if (!ended && (text[i] == '\0')) {
            ended = true;
        }
        SfpWriterPutByte(w, ended ? 0u : (uint8_t) text[i]);
    }
}

void SfpWriterPutText(SfpWriter *w, const char *text, size_t max) {
    size_t i;
    for (i = 0; (text != NULL) && (i < max) && (text[i] != '\0'); i++) {
        SfpWriterPutByte(w, (uint8_t) text[i]);
    }
}

size_t SfpWriterEnd(SfpWriter *w) {
    const uint16_t crc = w->crc;
    CobsPut(w, (uint8_t) (crc & 0xFFu));
    CobsPut(w, (uint8_t) (crc >> 8));
    if (w->overflow) {
        return 0u;
    }
    w->frame[w->code_pos] = w->code;
    if (w->len >= w->cap) {
        w->overflow = true;
        return 0u;
    }
    w->frame[w->len++] = 0u;
    return w->len;
}

size_t SfpEncodeFrame(uint8_t id, const uint8_t *payload, size_t payload_len, uint8_t *frame, size_t frame_cap) {
    SfpWriter w;
    size_t i;
    SfpWriterBegin(&w, id, frame, frame_cap);
    for (i = 0; i < payload_len; i++) {
        SfpWriterPutByte(&w, payload[i]);
    }
    return SfpWriterEnd(&w);
}

void SfpDeframerInit(SfpDeframer *d) {
    memset(d, 0, sizeof *d);
}

bool SfpDeframerPush(SfpDeframer *d, uint8_t byte, SfpFrame *frame) {
    size_t n;
    bool ok;
    if (byte != 0u) {
        if (d->len < sizeof d->buf) {
            d->buf[d->len++] = byte;
        } else {
            d->overflow = true;
        }
        return false;
    }
    if (d->overflow) {
        d->oversize++;
        d->overflow = false;
        d->len = 0u;
        return false;
    }
    if (d->len == 0u) {
        return false; /* idle delimiter */
    }
    ok = SfpCobsDecode(d->buf, d->len, d->buf, sizeof d->buf, &n);
    d->len = 0u;
    if (!ok || (n < 3u)) {
        d->cobs_errors++;
        return false;
    }
    if (SfpCrc16(0xFFFFu, d->buf, n - 2u) != (uint16_t) (d->buf[n - 2u] | ((uint16_t) d->buf[n - 1u] << 8))) {
        d->crc_errors++;
        return false;
    }
    d->frames++;
    frame->id = d->buf[0];
    frame->payload = &d->buf[1];
    frame->payload_len = n - 3u;
    return true;
}

//------------------------------------------------------------------------------
// End of file
