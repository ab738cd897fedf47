/*
 * crc32 — CRC-32 (IEEE 802.3, the zlib polynomial) for file records and blocks.
 * vt_crc32(0, buf, n) starts a CRC; pass the previous value to continue it.
 */
#ifndef VT_CRC32_H
#define VT_CRC32_H

#include <stddef.h>
#include <stdint.h>

uint32_t vt_crc32(uint32_t crc, const void *buf, size_t len);

#endif
