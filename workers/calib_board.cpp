// calib_board — ChArUco board geometry, picture, detection and per-camera
// initialisation on OpenCV 4.6 (aruco from contrib, calib3d). C interface only
// (calib_board.h); every OpenCV exception is caught here and becomes
// -VT_ELIBRARY with its message.

extern "C" {
#include "lib/error.h"
#include "lib/image.h"
}
#include "workers/calib_board.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <vector>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace {

cv::Ptr<cv::aruco::CharucoBoard> make_board(const calib_board *b)
{
	cv::Ptr<cv::aruco::Dictionary> dict = cv::aruco::getPredefinedDictionary(b->dictionary);
	return cv::aruco::CharucoBoard::create(b->squares_x, b->squares_y, (float)b->square,
					       (float)b->marker, dict);
}

// Nearest other corner of the same image (pixels): the local square size.
double nearest(const std::vector<cv::Point2f> &p, size_t i)
{
	double best = 1e30;
	for (size_t j = 0; j < p.size(); j++) {
		if (j == i)
			continue;
		double dx = p[j].x - p[i].x, dy = p[j].y - p[i].y;
		best = std::min(best, std::sqrt(dx * dx + dy * dy));
	}
	return best;
}

} // namespace

extern "C" int calib_board_check(const struct calib_board *b, struct vt_err *err)
{
	if (b->squares_x < 3 || b->squares_x > 41 || b->squares_y < 3 || b->squares_y > 41)
		return vt_errf(err, -VT_ECONFIG, "board: squares %dx%d: each must be in 3..41",
			       b->squares_x, b->squares_y);
	if (b->squares_y % 2 == 0)
		return vt_errf(err, -VT_ECONFIG,
			       "board: squares_y %d is even: OpenCV 4.6 changed the layout of "
			       "boards with an even number of rows, use an odd number",
			       b->squares_y);
	if (!(b->square > 0 && b->square < 1e5) || !(b->marker > 0 && b->marker < b->square))
		return vt_errf(err, -VT_ECONFIG,
			       "board: square %g, marker %g: need 0 < marker < square", b->square,
			       b->marker);
	if (b->dictionary < 0 || b->dictionary > cv::aruco::DICT_APRILTAG_36h11)
		return vt_errf(err, -VT_ECONFIG, "board: dictionary %d is not an OpenCV predefined one",
			       b->dictionary);
	try {
		cv::Ptr<cv::aruco::Dictionary> d = cv::aruco::getPredefinedDictionary(b->dictionary);
		int markers = b->squares_x * b->squares_y / 2;
		if (d->bytesList.rows < markers)
			return vt_errf(err, -VT_ECONFIG,
				       "board: %d markers, dictionary %d has only %d", markers,
				       b->dictionary, d->bytesList.rows);
	} catch (const std::exception &e) {
		return vt_errf(err, -VT_ELIBRARY, "board: OpenCV: %s", e.what());
	}
	return 0;
}

extern "C" size_t calib_board_n_corners(const struct calib_board *b)
{
	return (size_t)(b->squares_x - 1) * (size_t)(b->squares_y - 1);
}

extern "C" void calib_board_corner(const struct calib_board *b, int id, double *x, double *y)
{
	int nx = b->squares_x - 1;
	*x = (id % nx + 1) * b->square;
	*y = (id / nx + 1) * b->square;
}

extern "C" int calib_board_draw(const struct calib_board *b, double px_per_unit, int margin_px,
				struct vt_image *out, struct vt_err *err)
{
	int rc = calib_board_check(b, err);
	if (rc)
		return rc;
	double sq = b->square * px_per_unit;
	if (!(sq >= 4) || std::fabs(sq - std::round(sq)) > 1e-9 || margin_px < 0 || sq > 4096)
		return vt_errf(err, -VT_ERANGE,
			       "board picture: a square is %g pixels: it must be an integer >= 4",
			       sq);
	int S = (int)std::lround(sq), W = b->squares_x * S + 2 * margin_px,
	    H = b->squares_y * S + 2 * margin_px;
	if ((rc = img_alloc(out, (size_t)W, (size_t)H, 1, err)))
		return rc;
	try {
		cv::Mat pic;
		make_board(b)->draw(cv::Size(W, H), pic, margin_px, 1);
		if (pic.type() != CV_8UC1 || pic.cols != W || pic.rows != H)
			throw std::runtime_error("CharucoBoard::draw gave an unexpected image");
		for (int y = 0; y < H; y++)
			for (int x = 0; x < W; x++)
				out->data[(size_t)y * (size_t)W + (size_t)x] =
					pic.at<unsigned char>(y, x) / 255.0f;
	} catch (const std::exception &e) {
		img_free(out);
		return vt_errf(err, -VT_ELIBRARY, "board picture: OpenCV: %s", e.what());
	}
	return 0;
}

extern "C" int calib_board_detect(const struct calib_board *b, const struct vt_image *img,
				  double white, int win_px, struct calib_corners *out,
				  struct vt_err *err)
{
	out->n = 0;
	out->n_markers = 0;
	int rc = calib_board_check(b, err);
	if (rc)
		return rc;
	if (img->channels != 1 || img->width < 16 || img->height < 16 || img->width > 1 << 15 ||
	    img->height > 1 << 15 || !(white > 0))
		return vt_errf(err, -VT_ERANGE,
			       "board detection: need a 1-channel image of at least 16x16 and white > 0 "
			       "(got %zux%zux%zu, white %g)",
			       img->width, img->height, img->channels, white);
	try {
		int W = (int)img->width, H = (int)img->height;
		cv::Mat f(H, W, CV_32F, img->data), g8;
		f.convertTo(g8, CV_8U, 255.0 / white);
		cv::Ptr<cv::aruco::CharucoBoard> board = make_board(b);
		cv::Ptr<cv::aruco::DetectorParameters> par = cv::aruco::DetectorParameters::create();
		std::vector<std::vector<cv::Point2f>> mk, rej;
		std::vector<int> ids;
		cv::aruco::detectMarkers(g8, board->dictionary, mk, ids, par, rej);
		out->n_markers = ids.size();
		if (ids.empty())
			return 0;
		std::vector<cv::Point2f> cc;
		std::vector<int> cid;
		cv::aruco::interpolateCornersCharuco(mk, ids, g8, board, cc, cid, cv::noArray(),
						     cv::noArray(), 2);
		// Interpolation near the frame's edge can put several ids on one spot;
		// keep only the corners a single board-to-image homography agrees with
		// (a lens bends the board by a few pixels, a wrong id is a square off).
		if (cc.size() >= 8) {
			std::vector<cv::Point2f> bp;
			std::vector<double> nd;
			for (size_t i = 0; i < cc.size(); i++) {
				double x, y;
				calib_board_corner(b, cid[i], &x, &y);
				bp.emplace_back((float)x, (float)y);
				nd.push_back(nearest(cc, i));
			}
			std::nth_element(nd.begin(), nd.begin() + nd.size() / 2, nd.end());
			double thr = std::max(3.0, 0.25 * nd[nd.size() / 2]);
			std::vector<unsigned char> in;
			cv::Mat Hm = cv::findHomography(bp, cc, cv::RANSAC, thr, in, 2000, 0.999);
			if (Hm.empty()) {
				cc.clear();
			} else {
				size_t k = 0;
				for (size_t i = 0; i < cc.size(); i++)
					if (in[i]) {
						cc[k] = cc[i];
						cid[k++] = cid[i];
					}
				cc.resize(k);
				cid.resize(k);
			}
		} else {
			cc.clear(); // too few to check: not used (CALIB_MIN_CORNERS is larger)
		}
		// Sub-pixel on the float image, one corner at a time so each gets a
		// window fitted to its own square size (obliquity varies across a view).
		cv::Mat fs;
		f.convertTo(fs, CV_32F, 1.0 / white);
		// A box-filtered edge (a sharp print on square pixels) gives cornerSubPix
		// errors of ~0.05 px that depend on the edge's sub-pixel phase; smoothing
		// first spreads each edge's gradient over several pixels and removes them.
		// Measured (bench_calib, by obliquity): fixed sigma 2 px: 0.07 / 0.15 /
		// 0.23 px RMS at 20-30 / 30-40 / 40-50 deg; sigma 0.05 of the local square:
		// 0.067 / 0.061 / 0.074.
		for (size_t i = 0; i < cc.size() && out->n < CALIB_BOARD_MAX_CORNERS; i++) {
			int w = win_px;
			double nd = nearest(cc, i);
			if (w <= 0)
				w = (int)std::clamp(std::floor(0.15 * nd), 3.0, 8.0);
			cv::Point2f p0 = cc[i];
			if (p0.x < w + 2 || p0.y < w + 2 || p0.x > W - w - 3 || p0.y > H - w - 3)
				continue;
			std::vector<cv::Point2f> one(1, p0);
			// smoothing scaled to the corner's own square: an oblique view's
			// foreshortened squares need less of it, or the marker edges bleed in
			double sg = std::clamp(CALIB_BOARD_SMOOTH_REL * nd, 0.7, 2.5);
			int r = w + 2 + (int)std::ceil(3 * sg);
			int x0 = std::max(0, (int)p0.x - r), y0 = std::max(0, (int)p0.y - r);
			int x1 = std::min(W, (int)p0.x + r + 1), y1 = std::min(H, (int)p0.y + r + 1);
			cv::Mat patch;
			cv::GaussianBlur(fs(cv::Rect(x0, y0, x1 - x0, y1 - y0)), patch, cv::Size(0, 0), sg);
			one[0] = cv::Point2f(p0.x - (float)x0, p0.y - (float)y0);
			if (one[0].x < w + 1 || one[0].y < w + 1 || one[0].x > patch.cols - w - 2 ||
			    one[0].y > patch.rows - w - 2)
				continue;
			cv::cornerSubPix(patch, one, cv::Size(w, w), cv::Size(-1, -1),
					 cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT,
							  100, 1e-4));
			one[0].x += (float)x0;
			one[0].y += (float)y0;
			double dx = one[0].x - p0.x, dy = one[0].y - p0.y;
			if (!std::isfinite(one[0].x) || std::sqrt(dx * dx + dy * dy) > 0.5 * w)
				continue;
			out->id[out->n] = cid[i];
			out->px[out->n] = one[0].x + 0.5;
			out->py[out->n] = one[0].y + 0.5;
			out->n++;
		}
	} catch (const std::exception &e) {
		out->n = 0;
		return vt_errf(err, -VT_ELIBRARY, "board detection: OpenCV: %s", e.what());
	}
	return 0;
}

extern "C" double calib_board_normal_angle_deg(const double ra[3], const double rb[3])
{
	cv::Mat Ra, Rb;
	cv::Rodrigues(cv::Vec3d(ra[0], ra[1], ra[2]), Ra);
	cv::Rodrigues(cv::Vec3d(rb[0], rb[1], rb[2]), Rb);
	double c = Ra.at<double>(0, 2) * Rb.at<double>(0, 2) + Ra.at<double>(1, 2) * Rb.at<double>(1, 2) +
		   Ra.at<double>(2, 2) * Rb.at<double>(2, 2);
	return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / M_PI;
}

// k3 is held at 0: over the fields of view this rig uses (r^2 <= ~0.15) its
// r^6 term is below the noise and trades off against k1, k2 (the bundle
// adjustment, workers/calib_ba.h, may free it).
extern "C" int calib_board_init_camera(const struct calib_board *b, struct calib_init_view *views,
				       size_t n, size_t width, size_t height, struct calib_init *ci,
				       struct vt_err *err)
{
	if (n < 3)
		return vt_errf(err, -VT_ENUMERIC,
			       "camera initialisation: %zu usable views of the board, need >= 3", n);
	try {
		std::vector<std::vector<cv::Point3f>> obj(n);
		std::vector<std::vector<cv::Point2f>> im(n);
		for (size_t v = 0; v < n; v++) {
			const calib_corners *c = views[v].c;
			if (c->n < 6)
				return vt_errf(err, -VT_ENUMERIC,
					       "camera initialisation: view %zu has %zu corners, need >= 6",
					       v, c->n);
			for (size_t i = 0; i < c->n; i++) {
				double x, y;
				calib_board_corner(b, c->id[i], &x, &y);
				obj[v].emplace_back((float)x, (float)y, 0.f);
				im[v].emplace_back((float)(c->px[i] - 0.5), (float)(c->py[i] - 0.5));
			}
		}
		cv::Mat K = (cv::Mat_<double>(3, 3) << ci->fx, 0, ci->cx - 0.5, 0, ci->fy, ci->cy - 0.5,
			     0, 0, 1);
		cv::Mat D = cv::Mat::zeros(5, 1, CV_64F);
		// Degeneracy first, with the nominal intrinsics: parallel board planes
		// leave the focal length free, and calibrateCamera would still answer.
		std::vector<cv::Vec3d> r0(n);
		for (size_t v = 0; v < n; v++) {
			cv::Vec3d t;
			cv::solvePnP(obj[v], im[v], K, D, r0[v], t);
		}
		double spread = 0;
		for (size_t a = 0; a < n; a++)
			for (size_t c = a + 1; c < n; c++)
				spread = std::max(spread, calib_board_normal_angle_deg(&r0[a][0], &r0[c][0]));
		if (spread < 5.0)
			return vt_errf(err, -VT_ENUMERIC,
				       "camera initialisation: the %zu board poses are coplanar or parallel "
				       "(normals within %.2f deg, need >= 5 deg): the focal length is not "
				       "observable; tilt the board",
				       n, spread);
		std::vector<cv::Mat> rv, tv;
		double rms = cv::calibrateCamera(obj, im, cv::Size((int)width, (int)height), K, D, rv, tv,
						 cv::CALIB_USE_INTRINSIC_GUESS | cv::CALIB_FIX_K3,
						 cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS,
								  100, 1e-12));
		if (!std::isfinite(rms))
			return vt_errf(err, -VT_ENUMERIC, "camera initialisation: calibrateCamera diverged");
		ci->fx = K.at<double>(0, 0);
		ci->fy = K.at<double>(1, 1);
		ci->cx = K.at<double>(0, 2) + 0.5;
		ci->cy = K.at<double>(1, 2) + 0.5;
		for (int k = 0; k < 5; k++)
			ci->dist[k] = D.at<double>(k);
		ci->rms_px = rms;
		for (size_t v = 0; v < n; v++)
			for (int k = 0; k < 3; k++) {
				views[v].rvec[k] = rv[v].at<double>(k);
				views[v].tvec[k] = tv[v].at<double>(k);
			}
	} catch (const std::exception &e) {
		return vt_errf(err, -VT_ELIBRARY, "camera initialisation: OpenCV: %s", e.what());
	}
	return 0;
}
