/*
 * sha256 — SHA-256 digests of small documents, as lowercase hex.
 *
 * What a journal records of the plan and the rig it was started with
 * (daemon/sequencer.c), so that a resume under swapped files is refused.
 * GLib's GChecksum does the work (GLib comes with Aravis); this header is
 * the only place that knows it. Workload: a few kB per scan start.
 */
#ifndef VT_SHA256_H
#define VT_SHA256_H

#include <stddef.h>

#define SHA256_HEX_BYTES 65 /* 64 hex digits and a NUL */

/* Digest of data[0, len) into hex (SHA256_HEX_BYTES). Never fails. */
void sha256_hex(const void *data, size_t len, char hex[SHA256_HEX_BYTES]);

#endif
