// exrcpp — see exrcpp.h: OpenEXR C++ decoding for what OpenEXRCore 3.1 lacks (DWAA/DWAB).
#include "lib/exrcpp.h"

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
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

// The C++ library (3.1) allocates an attribute's declared size before
// reading it (a 493-byte file declaring a 1.9 GB "type" string took 2 GB
// and 18 s), and reads a chlist to its terminator and the fixed-size types
// by their size, not by the declared one, so a file whose declared sizes lie
// puts it out of step with the file. OpenEXRCore, which parsed the file
// first, accepts both. So: every declared size fits in the file, and the
// types the C++ reader does not read by declared size agree with it.
long fixed_size(const char *type)
{
	static const struct {
		const char *name;
		long size;
	} t[] = { { "box2i", 16 },	   { "box2f", 16 },	  { "int", 4 },
		  { "float", 4 },	   { "double", 8 },	  { "v2i", 8 },
		  { "v2f", 8 },		   { "v2d", 16 },	  { "v3i", 12 },
		  { "v3f", 12 },	   { "v3d", 24 },	  { "compression", 1 },
		  { "lineOrder", 1 },	   { "envmap", 1 },	  { "deepImageState", 1 },
		  { "tiledesc", 9 },	   { "rational", 8 },	  { "timecode", 8 },
		  { "keycode", 28 },	   { "chromaticities", 32 }, { "m33f", 36 },
		  { "m44f", 64 },	   { "m33d", 72 },	  { "m44d", 128 } };

	for (const auto &e : t)
		if (!std::strcmp(type, e.name))
			return e.size;
	return -1;
}

bool read_le32(FILE *f, int32_t *v)
{
	unsigned char b[4];

	if (std::fread(b, 1, 4, f) != 4)
		return false;
	*v = (int32_t)((uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 |
		       (uint32_t)b[3] << 24);
	return true;
}

// Does the value of a chlist / preview / stringvector of len bytes at the
// file position hold together (the C++ reader's own walk)? Leaves f after it.
bool value_fits(FILE *f, const char *type, int32_t len)
{
	long start = std::ftell(f);
	int32_t a, b;

	if (!std::strcmp(type, "chlist")) {
		for (;;) {
			int c, n = 0;
			while ((c = std::fgetc(f)) > 0)
				n++;
			if (c != 0)
				return false;
			if (n == 0)
				break;
			if (std::fseek(f, 16, SEEK_CUR))
				return false;
		}
		return std::ftell(f) - start == len;
	}
	if (!std::strcmp(type, "preview"))
		return len >= 8 && read_le32(f, &a) && read_le32(f, &b) && a >= 0 && b >= 0 &&
		       (int64_t)a * b * 4 == (int64_t)len - 8 && !std::fseek(f, len - 8, SEEK_CUR);
	if (!std::strcmp(type, "stringvector")) {
		for (long used = 0; used < len;) {
			if (len - used < 4 || !read_le32(f, &a) || a < 0 || a > len - used - 4 ||
			    std::fseek(f, a, SEEK_CUR))
				return false;
			used += 4 + a;
		}
		return true;
	}
	long fixed = fixed_size(type);
	return (fixed < 0 || fixed == len) && !std::fseek(f, len, SEEK_CUR);
}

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
			int32_t len;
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
			if (!read_le32(f, &len) || len < 0 || (pos = std::ftell(f)) < 0 ||
			    len > size - pos || !value_fits(f, name[1], len))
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
