// exrcpp — see exrcpp.h: OpenEXR C++ decoding for what OpenEXRCore 3.1 lacks (DWAA/DWAB).
#include "lib/exrcpp.h"

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <new>
#include <vector>

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfTiledInputFile.h>

namespace {

// Copy the overlap of a decoded chunk [cx0, cx0+cw) x [cy0, cy0+ch) with the region.
void copy_overlap(const float *chunk, size_t cx0, size_t cy0, size_t cw, size_t ch, size_t n,
		  size_t x, size_t y, size_t w, size_t h, float *out)
{
	size_t ox0 = std::max(cx0, x), oy0 = std::max(cy0, y);
	size_t ox1 = std::min(cx0 + cw, x + w), oy1 = std::min(cy0 + ch, y + h);

	for (size_t yy = oy0; yy < oy1; yy++)
		std::copy(chunk + ((yy - cy0) * cw + (ox0 - cx0)) * n,
			  chunk + ((yy - cy0) * cw + (ox1 - cx0)) * n,
			  out + ((yy - y) * w + (ox0 - x)) * n);
}

Imf::FrameBuffer frame(const char *const *names, size_t n, float *buf, int ox, int oy, size_t cw,
		       size_t ch)
{
	Imf::FrameBuffer fb;

	for (size_t k = 0; k < n; k++)
		fb.insert(names[k], Imf::Slice::Make(Imf::FLOAT, buf + k, Imath::V2i(ox, oy),
						     (int64_t)cw, (int64_t)ch, n * sizeof(float),
						     cw * n * sizeof(float)));
	return fb;
}

// Whether every attribute of every header declares a size the file can
// hold. The C++ library (3.1) allocates an attribute's declared size before
// reading it: a 493-byte file declaring a 1.9 GB "type" string took 2 GB
// and 18 s. OpenEXRCore, which parsed the file first, had accepted it.
bool header_sizes_fit(const char *path)
{
	FILE *f = std::fopen(path, "rb");
	unsigned char magic[8];
	long size, pos;
	bool ok = false, multipart;

	if (!f)
		return true; // the C++ library reports the open error
	if (std::fseek(f, 0, SEEK_END) || (size = std::ftell(f)) < 0 ||
	    std::fseek(f, 0, SEEK_SET) || std::fread(magic, 1, 8, f) != 8)
		goto out;
	multipart = magic[5] & 0x10;
	for (int part = 0; part < 65536; part++) {
		for (;;) {
			char name[2][256];
			unsigned char sz[4];
			int c = 0;
			for (int k = 0; k < 2; k++) {
				size_t i = 0;
				while ((c = std::fgetc(f)) > 0 && i < sizeof(name[k]) - 1)
					name[k][i++] = (char)c;
				if (c != 0)
					goto out; // EOF or a name past 255 bytes
				name[k][i] = 0;
				if (k == 0 && i == 0)
					break; // end of this header
			}
			if (!name[0][0])
				break;
			if (std::fread(sz, 1, 4, f) != 4)
				goto out;
			int32_t len = (int32_t)((uint32_t)sz[0] | (uint32_t)sz[1] << 8 |
						(uint32_t)sz[2] << 16 | (uint32_t)sz[3] << 24);
			if (len < 0 || (pos = std::ftell(f)) < 0 || len > size - pos ||
			    std::fseek(f, len, SEEK_CUR))
				goto out;
		}
		if (!multipart)
			break;
		int c = std::fgetc(f); // multi-part: an empty header ends the list
		if (c == 0)
			break;
		if (c == EOF || std::ungetc(c, f) == EOF)
			goto out;
	}
	ok = true;
out:
	std::fclose(f);
	return ok;
}

} // namespace

extern "C" int exrcpp_read_region(const char *path, bool tiled, size_t lines_per_chunk,
				  const char *const *names, size_t n, size_t x, size_t y, size_t w,
				  size_t h, float *out, size_t *chunks, struct vt_err *err)
{
	size_t count = 0;
	// The C++ library allocates a tile's buffers as its header declares them
	// (OpenEXRCore clips the tile to the image): without a cap a 500-byte
	// DWA file with 4 x 16777220 tiles cost ~1 GB and seconds. Our writers
	// use tiles of at most 1024 (plan tile_px); C++11 makes this once.
	static const bool limited = (Imf::Header::setMaxTileSize(4096, 4096), true);

	(void)limited;
	if (chunks)
		*chunks = 0;
	if (!header_sizes_fit(path))
		return vt_errf(err, -VT_ECORRUPT,
			       "exr %s: a header attribute is larger than the file (corrupt)", path);
	try {
		if (tiled) {
			Imf::TiledInputFile in(path);
			const Imath::Box2i dw = in.header().dataWindow();
			size_t tw = in.tileXSize(), th = in.tileYSize();
			// a tile is clipped to the data window: a header's 4 x 16777220
			// tiles on an 8 x 6 image must not cost a 800 MB buffer
			size_t bw = std::min(tw, (size_t)((int64_t)dw.max.x - dw.min.x + 1));
			size_t bh = std::min(th, (size_t)((int64_t)dw.max.y - dw.min.y + 1));
			std::vector<float> buf(bw * bh * n);

			for (size_t ty = y / th; ty <= (y + h - 1) / th; ty++) {
				for (size_t tx = x / tw; tx <= (x + w - 1) / tw; tx++) {
					Imath::Box2i b = in.dataWindowForTile((int)tx, (int)ty);
					size_t cw = (size_t)(b.max.x - b.min.x + 1);
					size_t ch = (size_t)(b.max.y - b.min.y + 1);

					in.setFrameBuffer(frame(names, n, buf.data(), b.min.x,
								b.min.y, cw, ch));
					in.readTile((int)tx, (int)ty);
					count++;
					copy_overlap(buf.data(), (size_t)(b.min.x - dw.min.x),
						     (size_t)(b.min.y - dw.min.y), cw, ch, n, x, y, w,
						     h, out);
				}
			}
		} else {
			Imf::InputFile in(path);
			const Imath::Box2i dw = in.header().dataWindow();
			size_t width = (size_t)((int64_t)dw.max.x - dw.min.x + 1);
			size_t height = (size_t)((int64_t)dw.max.y - dw.min.y + 1);
			size_t lpc = lines_per_chunk ? lines_per_chunk : 1;
			std::vector<float> buf(width * lpc * n);

			for (size_t cy = (y / lpc) * lpc; cy < y + h; cy += lpc) {
				size_t ch = std::min(lpc, height - cy);
				int y0 = (int)((int64_t)dw.min.y + (int64_t)cy);

				in.setFrameBuffer(frame(names, n, buf.data(), dw.min.x, y0, width,
							ch));
				in.readPixels(y0, y0 + (int)ch - 1);
				count++;
				copy_overlap(buf.data(), 0, cy, width, ch, n, x, y, w, h, out);
			}
		}
	} catch (const std::bad_alloc &) {
		return vt_errf(err, -ENOMEM, "exr %s: out of memory decoding pixels", path);
	} catch (const std::exception &e) {
		return vt_errf(err, -VT_ECORRUPT, "exr %s: decode (OpenEXR C++): %s", path,
			       e.what());
	}
	if (chunks)
		*chunks = count;
	return 0;
}
