// calib_lights — lights and the light turntable's axis from mirror-ball
// highlights (see calib_lights.h). Ceres behind a C interface.

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
extern "C" {
#include "workers/calib_lights.h"
}
#pragma GCC diagnostic pop

#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <Eigen/Dense>

namespace {

const double kDeg = M_PI / 180.0;

struct Ray {
	double o[3], d[3];
};

template <typename T>
void light_at(const T *P, const T *ax, double zref, double phi, T L[3])
{
	T dir[3] = { ax[0], ax[1], T(1) };
	T n = sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
	T aa[3] = { dir[0] / n * phi, dir[1] / n * phi, dir[2] / n * phi };
	T a[3] = { ax[2], ax[3], T(zref) };
	T q[3] = { P[0] - a[0], P[1] - a[1], P[2] - a[2] }, rq[3];
	ceres::AngleAxisRotatePoint(aa, q, rq);
	for (int i = 0; i < 3; i++)
		L[i] = a[i] + rq[i];
}

struct Highlight {
	Ray ray;
	double r, zref, phi;
	template <typename T>
	bool operator()(const T *c, const T *P, const T *ax, T *res) const
	{
		T oc[3], d[3];
		for (int i = 0; i < 3; i++) {
			oc[i] = ray.o[i] - c[i];
			d[i] = T(ray.d[i]);
		}
		T b = d[0] * oc[0] + d[1] * oc[1] + d[2] * oc[2];
		T cc = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - r * r;
		T disc = b * b - cc;
		T t = disc > T(1e-9) ? -b - sqrt(disc) : -b;
		T X[3], nrm[3];
		for (int i = 0; i < 3; i++)
			X[i] = ray.o[i] + t * d[i];
		T nl = sqrt((X[0] - c[0]) * (X[0] - c[0]) + (X[1] - c[1]) * (X[1] - c[1]) +
			    (X[2] - c[2]) * (X[2] - c[2]));
		for (int i = 0; i < 3; i++)
			nrm[i] = (X[i] - c[i]) / nl;
		T dn = d[0] * nrm[0] + d[1] * nrm[1] + d[2] * nrm[2];
		T L[3];
		light_at(P, ax, zref, phi, L);
		T v[3] = { L[0] - X[0], L[1] - X[1], L[2] - X[2] };
		T vl = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
		for (int i = 0; i < 3; i++)
			res[i] = v[i] / vl - (d[i] - 2.0 * dn * nrm[i]);
		return true;
	}
};

double incidence_deg(const Ray &ray, const double *c, double r)
{
	double oc[3] = { ray.o[0] - c[0], ray.o[1] - c[1], ray.o[2] - c[2] };
	double b = ray.d[0] * oc[0] + ray.d[1] * oc[1] + ray.d[2] * oc[2];
	double cc = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - r * r, disc = b * b - cc;
	if (disc <= 0)
		return 90;
	double t = -b - std::sqrt(disc), n[3];
	for (int i = 0; i < 3; i++)
		n[i] = (ray.o[i] + t * ray.d[i] - c[i]) / r;
	double cosi = -(ray.d[0] * n[0] + ray.d[1] * n[1] + ray.d[2] * n[2]);
	return std::acos(std::max(-1.0, std::min(1.0, cosi))) / kDeg;
}

} // namespace

extern "C" bool callight_highlight(const struct vt_image *lin, const double *circle,
				   double min_peak, int h, double *px, double *py, double *peak)
{
	size_t w = lin->width, ht = lin->height, best = 0;
	double bv = -1;
	auto val = [&](size_t x, size_t y) {
		const float *v = lin->data + (y * w + x) * lin->channels;
		double s = 0;
		for (size_t c = 0; c < lin->channels; c++)
			s += v[c];
		return s / (double)lin->channels;
	};
	for (size_t y = 0; y < ht; y++)
		for (size_t x = 0; x < w; x++) {
			if (circle && std::hypot(x + 0.5 - circle[0], y + 0.5 - circle[1]) > circle[2])
				continue;
			double v = val(x, y);
			if (v > bv) {
				bv = v;
				best = y * w + x;
			}
		}
	*peak = bv;
	if (!(bv > min_peak))
		return false;
	long bx = (long)(best % w), by = (long)(best / w);
	std::vector<double> win;
	for (long y = by - h; y <= by + h; y++)
		for (long x = bx - h; x <= bx + h; x++)
			if (x >= 0 && y >= 0 && x < (long)w && y < (long)ht)
				win.push_back(val((size_t)x, (size_t)y));
	std::nth_element(win.begin(), win.begin() + win.size() / 2, win.end());
	double bg = win[win.size() / 2], sw = 0, sx = 0, sy = 0;
	for (long y = by - h; y <= by + h; y++)
		for (long x = bx - h; x <= bx + h; x++) {
			if (x < 0 || y < 0 || x >= (long)w || y >= (long)ht)
				continue;
			double v = val((size_t)x, (size_t)y) - bg;
			if (v <= 0)
				continue;
			sw += v;
			sx += v * (x + 0.5);
			sy += v * (y + 0.5);
		}
	if (!(sw > 0))
		return false;
	*px = sx / sw;
	*py = sy / sw;
	return true;
}

extern "C" struct vec3 callight_position(const struct callight_result *r, int light,
					  double arc_deg)
{
	double P[3] = { r->light[light].x, r->light[light].y, r->light[light].z };
	vec3 d = v3_norm(r->axis_dir);
	double ax[4] = { d.x / d.z, d.y / d.z, r->axis_point.x, r->axis_point.y }, L[3];
	light_at(P, ax, r->axis_point.z, arc_deg * kDeg, L);
	return v3(L[0], L[1], L[2]);
}

extern "C" int callight_fit(const struct rig *init, const struct callight_obs *obs, size_t n_obs,
			    size_t n_pos, double radius_mm, struct callight_result *r,
			    struct vt_err *err)
{
	std::memset(r, 0, sizeof(*r));
	if (n_pos < CALLIGHT_MIN_POSITIONS || n_pos > CALLIGHT_MAX_POSITIONS)
		return vt_errf(err, -VT_ERANGE,
			       "lights: %zu mirror-ball places; need %d..%d (from one place the ball "
			       "shows the lights' directions, not their distances)",
			       n_pos, CALLIGHT_MIN_POSITIONS, CALLIGHT_MAX_POSITIONS);
	if (!(radius_mm > 0))
		return vt_errf(err, -VT_ERANGE, "lights: ball radius %g mm", radius_mm);
	try {
		std::vector<Ray> rays(n_obs);
		std::vector<int> seen_light(init->n_lights, 0);
		for (size_t k = 0; k < n_obs; k++) {
			const callight_obs &o = obs[k];
			if (o.position < 0 || (size_t)o.position >= n_pos || o.camera < 0 ||
			    (size_t)o.camera >= init->n_cameras || o.light < 0 ||
			    (size_t)o.light >= init->n_lights || !std::isfinite(o.px) ||
			    !std::isfinite(o.py) || !std::isfinite(o.arc_deg))
				return vt_errf(err, -VT_ERANGE,
					       "lights: observation %zu (place %d, camera %d, light %d) is out "
					       "of range", k, o.position, o.camera, o.light);
			vec3 org, dir;
			rig_camera_ray(&init->cam[o.camera], o.px, o.py, &org, &dir);
			rays[k] = Ray{ { org.x, org.y, org.z }, { dir.x, dir.y, dir.z } };
			seen_light[o.light]++;
		}
		for (size_t i = 0; i < init->n_lights; i++)
			if (!seen_light[i])
				return vt_errf(err, -VT_ERANGE, "lights: light %zu has no highlight", i);
		// ball centres from the highlights: per camera the mean ray, closest point, + r
		std::vector<double> ball(3 * n_pos);
		for (size_t p = 0; p < n_pos; p++) {
			Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
			Eigen::Vector3d b = Eigen::Vector3d::Zero(), dm = Eigen::Vector3d::Zero();
			int ncam = 0;
			for (size_t c = 0; c < init->n_cameras; c++) {
				double sx = 0, sy = 0;
				int m = 0;
				for (size_t k = 0; k < n_obs; k++)
					if (obs[k].position == (int)p && obs[k].camera == (int)c) {
						sx += obs[k].px;
						sy += obs[k].py;
						m++;
					}
				if (!m)
					continue;
				vec3 org, dir;
				rig_camera_ray(&init->cam[c], sx / m, sy / m, &org, &dir);
				Eigen::Vector3d o(org.x, org.y, org.z), d(dir.x, dir.y, dir.z);
				Eigen::Matrix3d Q = Eigen::Matrix3d::Identity() - d * d.transpose();
				A += Q;
				b += Q * o;
				dm += d;
				ncam++;
			}
			if (ncam < 2)
				return vt_errf(err, -VT_ERANGE,
					       "lights: mirror-ball place %zu is seen by %d camera(s); need 2",
					       p, ncam);
			Eigen::Vector3d X = A.ldlt().solve(b) + radius_mm * dm.normalized();
			for (int i = 0; i < 3; i++)
				ball[3 * p + i] = X[i];
		}
		double path = 0;
		for (size_t p = 1; p < n_pos; p++)
			path += std::sqrt(std::pow(ball[3 * p] - ball[3 * p - 3], 2) +
					  std::pow(ball[3 * p + 1] - ball[3 * p - 2], 2) +
					  std::pow(ball[3 * p + 2] - ball[3 * p - 1], 2));
		if (path < CALLIGHT_MIN_PATH_MM)
			return vt_errf(err, -VT_ERANGE,
				       "lights: the %zu mirror-ball places span a path of %.0f mm; need "
				       "%.0f mm for the lights' distances",
				       n_pos, path, CALLIGHT_MIN_PATH_MM);
		std::vector<double> P(3 * init->n_lights);
		for (size_t i = 0; i < init->n_lights; i++) {
			vec3 L = rig_light_position(init, i, 0);
			P[3 * i] = L.x, P[3 * i + 1] = L.y, P[3 * i + 2] = L.z;
		}
		double zref = init->light_arc_z0_mm;
		double ax[4] = { 0, 0, 0, 0 };
		std::vector<char> use(n_obs, 1);
		for (size_t k = 0; k < n_obs; k++)
			if (incidence_deg(rays[k], &ball[3 * obs[k].position], radius_mm) > 75)
				use[k] = 0;
		Eigen::MatrixXd jtj;
		double ssr = 0;
		size_t nres = 0;
		int np = (int)(3 * n_pos + 3 * init->n_lights + 4);
		for (int pass = 0; pass < 2; pass++) {
			ceres::Problem::Options po;
			po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
			ceres::Problem prob(po);
			ceres::HuberLoss huber(2e-3);
			std::vector<ceres::ResidualBlockId> ids;
			for (size_t p = 0; p < n_pos; p++)
				prob.AddParameterBlock(&ball[3 * p], 3);
			for (size_t i = 0; i < init->n_lights; i++)
				prob.AddParameterBlock(&P[3 * i], 3);
			prob.AddParameterBlock(ax, 4);
			nres = 0;
			for (size_t k = 0; k < n_obs; k++) {
				if (!use[k])
					continue;
				Highlight *h = new Highlight{ rays[k], radius_mm, zref, obs[k].arc_deg * kDeg };
				prob.AddResidualBlock(
					new ceres::AutoDiffCostFunction<Highlight, 3, 3, 3, 4>(h), &huber,
					&ball[3 * obs[k].position], &P[3 * obs[k].light], ax);
				nres++;
			}
			if (nres < (size_t)np)
				return vt_errf(err, -VT_ERANGE, "lights: %zu usable highlights for %d unknowns",
					       nres, np);
			ceres::Solver::Options so;
			so.linear_solver_type = ceres::DENSE_QR;
			so.max_num_iterations = 100;
			so.logging_type = ceres::SILENT;
			so.num_threads = 2;
			so.function_tolerance = 1e-14;
			so.parameter_tolerance = 1e-12;
			ceres::Solver::Summary sum;
			ceres::Solve(so, &prob, &sum);
			if (sum.termination_type == ceres::FAILURE || !std::isfinite(sum.final_cost))
				return vt_errf(err, -VT_ENUMERIC, "lights: the fit failed: %s",
					       sum.message.c_str());
			ceres::Problem::EvaluateOptions eo;
			eo.apply_loss_function = false;
			ceres::CRSMatrix J;
			std::vector<double> res;
			double cost = 0;
			prob.Evaluate(eo, &cost, &res, nullptr, &J);
			jtj = Eigen::MatrixXd::Zero(np, np);
			std::vector<double> row(np);
			for (int rr = 0; rr < J.num_rows; rr++) {
				std::fill(row.begin(), row.end(), 0.0);
				for (int k = J.rows[rr]; k < J.rows[rr + 1]; k++)
					row[J.cols[k]] = J.values[k];
				for (int k = J.rows[rr]; k < J.rows[rr + 1]; k++)
					for (int l = J.rows[rr]; l < J.rows[rr + 1]; l++)
						jtj(J.cols[k], J.cols[l]) += J.values[k] * J.values[l];
			}
			ssr = 2 * cost;
			if (pass == 1)
				break;
			// drop outliers (a highlight of a stray reflection) at 5 robust sigmas
			std::vector<double> rn;
			std::vector<size_t> idx;
			for (size_t k = 0, b = 0; k < n_obs; k++) {
				if (!use[k])
					continue;
				rn.push_back(std::sqrt(res[3 * b] * res[3 * b] + res[3 * b + 1] * res[3 * b + 1] +
						       res[3 * b + 2] * res[3 * b + 2]));
				idx.push_back(k);
				b++;
			}
			std::vector<double> s = rn;
			std::nth_element(s.begin(), s.begin() + s.size() / 2, s.end());
			double lim = std::max(5 * 1.2 * s[s.size() / 2], 1e-4);
			for (size_t b = 0; b < rn.size(); b++)
				if (rn[b] > lim)
					use[idx[b]] = 0;
			for (size_t k = 0; k < n_obs; k++)
				if (use[k] && incidence_deg(rays[k], &ball[3 * obs[k].position], radius_mm) > 75)
					use[k] = 0;
		}
		r->n_used = nres;
		r->n_rejected = n_obs - nres;
		r->rms_mrad = 1e3 * std::sqrt(ssr / (double)nres);
		double dof = 3.0 * (double)nres - np, s2 = ssr / std::max(dof, 1.0);
		Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(jtj);
		double lmax = es.eigenvalues().maxCoeff(), lmin = es.eigenvalues().minCoeff();
		if (!(lmin > 1e-14 * lmax))
			return vt_errf(err, -VT_ERANGE,
				       "lights: the lights are not determined by these highlights (condition "
				       "%.3g); add mirror-ball places",
				       lmax / std::max(lmin, 1e-300));
		Eigen::MatrixXd cov = es.eigenvectors() * es.eigenvalues().cwiseInverse().asDiagonal() *
				      es.eigenvectors().transpose() * s2;
		for (size_t p = 0; p < n_pos; p++)
			r->ball[p] = v3(ball[3 * p], ball[3 * p + 1], ball[3 * p + 2]);
		size_t off = 3 * n_pos;
		for (size_t i = 0; i < init->n_lights; i++) {
			r->light[i] = v3(P[3 * i], P[3 * i + 1], P[3 * i + 2]);
			for (int j = 0; j < 3; j++)
				r->sigma_light_mm[i][j] = std::sqrt(cov(off + 3 * i + j, off + 3 * i + j));
		}
		off += 3 * init->n_lights;
		r->axis_dir = v3_norm(v3(ax[0], ax[1], 1));
		r->axis_point = v3(ax[2], ax[3], zref);
		r->sigma_axis_deg = std::sqrt(cov(off, off) + cov(off + 1, off + 1)) / kDeg;
		r->sigma_axis_mm = std::sqrt(cov(off + 2, off + 2) + cov(off + 3, off + 3));
		return 0;
	} catch (const std::bad_alloc &) {
		return vt_errf(err, -ENOMEM, "lights: out of memory");
	} catch (...) {
		return vt_errf(err, -VT_ELIBRARY, "lights: the solver failed");
	}
}

extern "C" void callight_apply(const struct callight_result *r, struct rig *rig)
{
	for (size_t i = 0; i < rig->n_lights; i++) {
		vec3 d = v3_sub(r->light[i], v3(0, 0, rig->light_arc_z0_mm));
		rig_light &l = rig->light[i];
		l.distance_mm = v3_len(d);
		l.elevation_deg = std::asin(d.z / l.distance_mm) / kDeg;
		l.azimuth_deg = std::atan2(d.y, d.x) / kDeg;
	}
}

extern "C" json_t *callight_result_json(const struct callight_result *r, size_t n_lights,
					 size_t n_pos)
{
	json_t *lights = json_array(), *balls = json_array();
	for (size_t i = 0; i < n_lights; i++)
		json_array_append_new(lights, json_pack("{s:[fff], s:[fff]}", "position_mm",
							r->light[i].x, r->light[i].y, r->light[i].z,
							"sigma_mm", r->sigma_light_mm[i][0],
							r->sigma_light_mm[i][1], r->sigma_light_mm[i][2]));
	for (size_t p = 0; p < n_pos; p++)
		json_array_append_new(balls, json_pack("[fff]", r->ball[p].x, r->ball[p].y, r->ball[p].z));
	return json_pack("{s:s, s:o, s:{s:[fff], s:[fff], s:f, s:f}, s:o, s:f, s:I, s:I}", "method",
			 "mirror-ball highlights", "lights_at_arc_0", lights, "light_turntable_axis",
			 "point_mm", r->axis_point.x, r->axis_point.y, r->axis_point.z, "direction",
			 r->axis_dir.x, r->axis_dir.y, r->axis_dir.z, "sigma_direction_deg",
			 r->sigma_axis_deg, "sigma_point_mm", r->sigma_axis_mm, "ball_centres_mm", balls,
			 "rms_mrad", r->rms_mrad, "highlights_used", (json_int_t)r->n_used,
			 "highlights_rejected", (json_int_t)r->n_rejected);
}
