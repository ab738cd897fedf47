// exrcpp — see exrcpp.h: OpenEXR C++ decoding for what OpenEXRCore 3.1 lacks (DWAA/DWAB).
#include "lib/exrcpp.h"

#include <algorithm>
#include <cerrno>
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
