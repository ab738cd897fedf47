#include "lib/sha256.h"

#include <stdio.h>

#include <glib.h>

void sha256_hex(const void *data, size_t len, char hex[SHA256_HEX_BYTES])
{
	GChecksum *c = g_checksum_new(G_CHECKSUM_SHA256);
	const unsigned char *p = data;

	/* g_checksum_update takes a gssize: feed very large inputs in pieces */
	while (len) {
		size_t n = len > (1u << 30) ? (1u << 30) : len;
		g_checksum_update(c, p, (gssize)n);
		p += n;
		len -= n;
	}
	snprintf(hex, SHA256_HEX_BYTES, "%s", g_checksum_get_string(c));
	g_checksum_free(c);
}
