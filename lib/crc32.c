#include "lib/crc32.h"

#include <zlib.h>

/* zlib is already linked through OpenEXR and libpng; its crc32 is the standard one. */
uint32_t vt_crc32(uint32_t crc, const void *buf, size_t len)
{
	const unsigned char *p = buf;

	while (len) {
		uInt n = len > (1u << 30) ? (1u << 30) : (uInt)len;
		crc = (uint32_t)crc32(crc, p, n);
		p += n;
		len -= n;
	}
	return crc;
}
