/**
 * @file test_sfp.c
 * @brief Checks the C encoder against the golden vectors: CRC, COBS, every packet frame byte for byte,
 * decode-then-encode through SfpDeframer, and buffers one byte too small. Exits non-zero on any mismatch.
 * With the argument "rawimu" it instead reads lines of 11 integers (seq t_us accel[3] gyro[3] mag[3])
 * from stdin and prints each RawImu frame in hex, for differential tests against Python.
 * Build: cc -std=c99 -Wall -Wextra -pedantic -I. sfp.c test_sfp.c -o test_sfp
 */

#include <stdio.h>
#include <stdlib.h>
#include "sfp.h"
#include "sfp_vectors.h"

static int failures = 0;

static void Check(const int ok, const char *what, const char *name) {
    if (!ok) {
        failures++;
        printf("FAIL %s: %s\n", what, name);
    }
}

static int RawImuFromStdin(void) {
    long v[11];
    uint8_t frame[SFP_RAW_IMU_FRAME_LEN];
    while (scanf("%ld %ld %ld %ld %ld %ld %ld %ld %ld %ld %ld", &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6],
                 &v[7], &v[8], &v[9], &v[10]) == 11) {
        SfpRawImu m;
        size_t i, n;
        m.seq = (uint16_t) v[0];
        m.t_us = (uint32_t) v[1];
        for (i = 0; i < 3u; i++) {
            m.accel_counts[i] = (int16_t) v[2 + i];
            m.gyro_counts[i] = (int16_t) v[5 + i];
            m.mag_counts[i] = (int16_t) v[8 + i];
        }
        n = SfpEncodeRawImu(&m, frame, sizeof frame);
        for (i = 0; i < n; i++) {
            printf("%02x", frame[i]);
        }
        printf("\n");
    }
    return 0;
}

int main(int argc, char **argv) {
    size_t i, k;
    uint8_t out[SFP_MAX_FRAME_LEN * 3];
    SfpDeframer deframer;

    if ((argc > 1) && (strcmp(argv[1], "rawimu") == 0)) {
        return RawImuFromStdin();
    }
    for (i = 0; i < SFP_CRC_VECTOR_COUNT; i++) {
        const SfpCrcVector *v = &sfpCrcVectors[i];
        Check(SfpCrc16(0xFFFFu, v->data, v->len) == v->crc, "crc", v->name);
    }
    for (i = 0; i < SFP_COBS_VECTOR_COUNT; i++) {
        const SfpCobsVector *v = &sfpCobsVectors[i];
        size_t n = SfpCobsEncode(v->data, v->len, out, sizeof out);
        size_t m = 0u;
        Check((n == v->encoded_len) && (memcmp(out, v->encoded, n) == 0), "cobs encode", v->name);
        Check(SfpCobsEncode(v->data, v->len, out, v->encoded_len - 1u) == 0u, "cobs encode short buffer", v->name);
        Check(SfpCobsDecode(v->encoded, v->encoded_len, out, sizeof out, &m) && (m == v->len) &&
                  ((m == 0u) || (memcmp(out, v->data, m) == 0)),
              "cobs decode", v->name);
    }
    for (i = 0; i < SFP_PACKET_VECTOR_COUNT; i++) {
        const SfpPacketVector *v = &sfpPacketVectors[i];
        size_t n = v->encode(out, sizeof out);
        Check((n == v->frame_len) && (memcmp(out, v->frame, n) == 0), "encode", v->name);
        Check(v->encode(out, v->frame_len - 1u) == 0u, "encode into a buffer one byte short", v->name);
        if (v->reencode != NULL) {
            SfpFrame frame;
            int got = 0;
            SfpDeframerInit(&deframer);
            SfpDeframerPush(&deframer, 0u, &frame); /* idle delimiter first */
            for (k = 0; k < v->frame_len; k++) {
                if (SfpDeframerPush(&deframer, v->frame[k], &frame)) {
                    got++;
                    n = v->reencode(&frame, out, sizeof out);
                    Check((n == v->frame_len) && (memcmp(out, v->frame, n) == 0), "decode then encode", v->name);
                }
            }
            Check(got == 1, "deframe", v->name);
            /* One flipped bit must be caught by the CRC or the COBS check. */
            SfpDeframerInit(&deframer);
            for (k = 0; k < v->frame_len; k++) {
                uint8_t b = v->frame[k];
                if (k == v->frame_len / 2u) {
                    b ^= 0x10u;
                }
                Check(!SfpDeframerPush(&deframer, b, &frame) || (b == 0u), "bit flip detected", v->name);
            }
            Check(deframer.frames == 0u, "bit flip not counted as good", v->name);
        }
    }
    if (failures != 0) {
        printf("sfp: %d failures\n", failures);
        return 1;
    }
    printf("sfp: %u crc, %u cobs, %u packet vectors passed\n", (unsigned) SFP_CRC_VECTOR_COUNT,
           (unsigned) SFP_COBS_VECTOR_COUNT, (unsigned) SFP_PACKET_VECTOR_COUNT);
    return 0;
}
