// calib_monitor — monitor plane and pitch fit (see calib_monitor.h). Ceres
// behind a C interface; nothing here prints or throws past the boundary.

// lib/rig.h has a function and a struct both named rig_response, which C++ flags
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
extern "C" {
#include "workers/calib_monitor.h"
}
#pragma GCC diagnostic pop

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <Eigen/Dense>

namespace {

const double kDeg = M_PI / 180.0;

// Brown–Conrady projection of a lab point, as lib/rig.c's rig_camera_project.
template <typename T>
bool project(const rig_camera &c, const T p[3], T *px, T *py)
{
	T d[3] = { p[0] - c.center.x, p[1] - c.center.y, p[2] - c.center.z };
	T q[3];
	for (int i = 0; i < 3; i++)
		q[i] = c.R.m[i][0] * d[0] + c.R.m[i][1] * d[1] + c.R.m[i][2] * d[2];
	if (!(q[2] > T(1e-9)))
		return false;
	T x = q[0] / q[2], y = q[1] / q[2], r2 = x * x + y * y;
	const double *k = c.dist;
	T rad = T(1) + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
	T xd = x * rad + 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x);
	T yd = y * rad + k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y;
	*px = c.fx * xd + c.cx;
	*py = c.fy * yd + c.cy;
	return true;
}

// The monitor point of (u, v) in the lab at turntable angle theta, from the
// parameters: omega (rotation of the initial axes), t (origin shift), log pitch.
struct Frame0 {
	double o[3], U[3], V[3], s0;
};

template <typename T>
void monitor_point(const Frame0 &f, const T *omega, const T *t, const T *ls, double u, double v,
		   double ct, double st, T out[3])
{
	T U0[3] = { T(f.U[0]), T(f.U[1]), T(f.U[2]) }, V0[3] = { T(f.V[0]), T(f.V[1]), T(f.V[2]) };
	T U[3], V[3];
	ceres::AngleAxisRotatePoint(omega, U0, U);
	ceres::AngleAxisRotatePoint(omega, V0, V);
	T s = f.s0 * exp(ls[0]);
	T p[3];
	for (int i = 0; i < 3; i++)
		p[i] = f.o[i] + t[i] + s * (u * U[i] + v * V[i]);
	out[0] = ct * p[0] - st * p[1];
	out[1] = st * p[0] + ct * p[1];
	out[2] = p[2];
}

struct Reproj {
	const rig_camera *cam;
	const Frame0 *f;
	double u, v, px, py, ct, st;
	template <typename T>
	bool operator()(const T *omega, const T *t, const T *ls, T *r) const
	{
		T p[3], x, y;
		monitor_point(*f, omega, t, ls, u, v, ct, st, p);
		if (!project(*cam, p, &x, &y))
			return false;
		r[0] = x - px;
		r[1] = y - py;
		return true;
	}
};

struct Obs {
	int view;
	size_t i;
};

double residual_norm(const rig_camera &cam, const Frame0 &f, const double *om, const double *t,
		     const double *ls, const calmon_view &v, size_t i)
{
	double th = v.turntable_deg * kDeg, p[3], x, y;
	monitor_point(f, om, t, ls, v.uv[2 * i], v.uv[2 * i + 1], std::cos(th), std::sin(th), p);
	if (!project(cam, p, &x, &y))
		return INFINITY;
	return std::hypot(x - v.px[2 * i], y - v.px[2 * i + 1]);
}

int solve(const rig_camera *cams, const Frame0 &f, const calmon_view *views,
	  const std::vector<Obs> &obs, bool fix_pitch, int iters, double *om, double *t,
	  double *ls, Eigen::Matrix<double, 7, 7> *jtj, double *ssr)
{
	ceres::Problem::Options po;
	po.cost_function_ownership = ceres::TAKE_OWNERSHIP;
	po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
	ceres::Problem prob(po);
	ceres::HuberLoss huber(1.0);
	for (const Obs &o : obs) {
		const calmon_view &v = views[o.view];
		double th = v.turntable_deg * kDeg;
		Reproj *c = new Reproj{ &cams[v.camera], &f, v.uv[2 * o.i], v.uv[2 * o.i + 1],
					v.px[2 * o.i], v.px[2 * o.i + 1], std::cos(th), std::sin(th) };
		prob.AddResidualBlock(new ceres::AutoDiffCostFunction<Reproj, 2, 3, 3, 1>(c), &huber,
				      om, t, ls);
	}
	if (fix_pitch)
		prob.SetParameterBlockConstant(ls);
	ceres::Solver::Options so;
	so.linear_solver_type = ceres::DENSE_QR;
	so.max_num_iterations = iters;
	so.logging_type = ceres::SILENT;
	so.minimizer_progress_to_stdout = false;
	so.num_threads = 2;
	so.function_tolerance = 1e-12;
	so.parameter_tolerance = 1e-12;
	so.gradient_tolerance = 1e-14;
	ceres::Solver::Summary sum;
	ceres::Solve(so, &prob, &sum);
	if (sum.termination_type == ceres::FAILURE || !std::isfinite(sum.final_cost))
		return -1;
	// J^T J without the loss (the Gauss-Newton information of the inliers)
	ceres::Problem::EvaluateOptions eo;
	eo.apply_loss_function = false;
	eo.num_threads = 2;
	ceres::CRSMatrix J;
	std::vector<double> res;
	double cost = 0;
	prob.Evaluate(eo, &cost, &res, nullptr, &J);
	jtj->setZero();
	std::vector<double> row(7);
	for (int r = 0; r < J.num_rows; r++) {
		std::fill(row.begin(), row.end(), 0.0);
		for (int k = J.rows[r]; k < J.rows[r + 1]; k++)
			row[J.cols[k]] = J.values[k];
		for (int a = 0; a < 7; a++)
			for (int b = 0; b < 7; b++)
				(*jtj)(a, b) += row[a] * row[b];
	}
	*ssr = 2 * cost;
	return 0;
}

} // namespace

extern "C" int calmon_fit(const struct rig_camera *cams, size_t n_cams,
			  const struct rig_monitor *init, const struct calmon_view *views,
			  size_t n_views, const struct calmon_opts *o, struct calmon_result *r,
			  struct vt_err *err)
{
	calmon_opts d = { 0, 50 };
	if (o)
		d = *o;
	if (d.max_iterations <= 0)
		d.max_iterations = 50;
	std::memset(r, 0, sizeof(*r));
	r->mon = *init;
	try {
		std::vector<Obs> obs;
		int first_cam = -1;
		bool many_centres = false, many_angles = false;
		double first_angle = 0;
		for (size_t k = 0; k < n_views; k++) {
			const calmon_view &v = views[k];
			if (v.camera < 0 || (size_t)v.camera >= n_cams)
				return vt_errf(err, -VT_ERANGE, "monitor %s: view %zu names camera %d of %zu",
					       init->name, k, v.camera, n_cams);
			if (!v.n)
				continue;
			if (first_cam < 0) {
				first_cam = v.camera;
				first_angle = v.turntable_deg;
			}
			vec3 dc = v3_sub(cams[v.camera].center, cams[first_cam].center);
			if (v3_len(dc) > 1.0)
				many_centres = true;
			if (init->on_turntable && std::fabs(v.turntable_deg - first_angle) > 1.0)
				many_angles = true;
			for (size_t i = 0; i < v.n; i++) {
				if (!std::isfinite(v.px[2 * i]) || !std::isfinite(v.px[2 * i + 1]) ||
				    !std::isfinite(v.uv[2 * i]) || !std::isfinite(v.uv[2 * i + 1]))
					return vt_errf(err, -VT_ERANGE,
						       "monitor %s: view %zu point %zu is not finite",
						       init->name, k, i);
				obs.push_back(Obs{ (int)k, i });
			}
		}
		bool fix = d.pitch_prior_mm > 0;
		if (obs.size() < 20)
			return vt_errf(err, -VT_ERANGE,
				       "monitor %s: %zu correspondences; at least 20 are needed "
				       "(does any camera see it?)",
				       init->name, obs.size());
		if (!many_centres && !many_angles && !fix)
			return vt_errf(err, -VT_ERANGE,
				       "monitor %s: seen by camera %s only, from one place: its distance "
				       "and pitch trade off along that camera's rays; add a camera or "
				       "give the datasheet pitch (pitch_prior_mm)",
				       init->name, cams[first_cam].serial);
		Frame0 f;
		f.o[0] = init->origin.x, f.o[1] = init->origin.y, f.o[2] = init->origin.z;
		f.U[0] = init->u_axis.x, f.U[1] = init->u_axis.y, f.U[2] = init->u_axis.z;
		f.V[0] = init->v_axis.x, f.V[1] = init->v_axis.y, f.V[2] = init->v_axis.z;
		f.s0 = fix ? d.pitch_prior_mm : init->pitch_mm;
		double om[3] = { 0, 0, 0 }, t[3] = { 0, 0, 0 }, ls[1] = { 0 }, ssr = 0;
		Eigen::Matrix<double, 7, 7> jtj;
		if (solve(cams, f, views, obs, fix, d.max_iterations, om, t, ls, &jtj, &ssr))
			return vt_errf(err, -VT_ENUMERIC, "monitor %s: the fit failed", init->name);
		// drop gross outliers (a wrong Gray period) at 5 robust sigmas, re-fit once
		std::vector<double> rn(obs.size());
		for (size_t k = 0; k < obs.size(); k++)
			rn[k] = residual_norm(cams[views[obs[k].view].camera], f, om, t, ls,
					      views[obs[k].view], obs[k].i);
		std::vector<double> sorted = rn;
		std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
		double med = sorted[sorted.size() / 2], lim = std::max(5 * 1.2 * med, 0.05);
		std::vector<Obs> in;
		for (size_t k = 0; k < obs.size(); k++)
			if (rn[k] <= lim)
				in.push_back(obs[k]);
		r->n_outliers = obs.size() - in.size();
		if (in.size() < 20)
			return vt_errf(err, -VT_ENUMERIC, "monitor %s: %zu of %zu points are outliers",
				       init->name, r->n_outliers, obs.size());
		if (solve(cams, f, views, in, fix, d.max_iterations, om, t, ls, &jtj, &ssr))
			return vt_errf(err, -VT_ENUMERIC, "monitor %s: the re-fit failed", init->name);
		r->n_used = in.size();
		// the covariance of the free parameters, scaled by the residual variance
		int np = fix ? 6 : 7;
		Eigen::MatrixXd A = jtj.topLeftCorner(np, np);
		double dof = 2.0 * (double)in.size() - np, s2 = ssr / std::max(dof, 1.0);
		Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(A);
		double lmax = es.eigenvalues().maxCoeff(), lmin = es.eigenvalues().minCoeff();
		if (!(lmin > 1e-13 * lmax))
			return vt_errf(err, -VT_ERANGE,
				       "monitor %s: the plane is not determined by these views "
				       "(condition %.3g); add cameras or angles, or give pitch_prior_mm",
				       init->name, lmax / std::max(lmin, 1e-300));
		Eigen::MatrixXd cov = es.eigenvectors() *
				      es.eigenvalues().cwiseInverse().asDiagonal() *
				      es.eigenvectors().transpose() * s2;
		double pitch = f.s0 * std::exp(ls[0]);
		if (!fix && std::sqrt(cov(6, 6)) > 0.01)
			return vt_errf(err, -VT_ERANGE,
				       "monitor %s: pitch is unobservable from these views (sigma %.2g %%); "
				       "add a camera or give the datasheet pitch (pitch_prior_mm)",
				       init->name, 100 * std::sqrt(cov(6, 6)));
		// the fitted monitor
		double U0[3] = { f.U[0], f.U[1], f.U[2] }, V0[3] = { f.V[0], f.V[1], f.V[2] }, U[3],
		       V[3];
		ceres::AngleAxisRotatePoint(om, U0, U);
		ceres::AngleAxisRotatePoint(om, V0, V);
		r->mon.origin = v3(f.o[0] + t[0], f.o[1] + t[1], f.o[2] + t[2]);
		r->mon.u_axis = v3_norm(v3(U[0], U[1], U[2]));
		r->mon.v_axis = v3_norm(v3(V[0], V[1], V[2]));
		r->mon.pitch_mm = pitch;
		r->pitch_fixed = fix;
		for (int i = 0; i < 3; i++)
			r->sigma_origin_mm[i] = std::sqrt(cov(3 + i, 3 + i));
		// rotation uncertainty: tilt of the normal and spin about it
		vec3 nrm = v3_norm(v3_cross(r->mon.v_axis, r->mon.u_axis));
		Eigen::Vector3d n(nrm.x, nrm.y, nrm.z);
		Eigen::Matrix3d co = cov.topLeftCorner(3, 3);
		double spin = n.transpose() * co * n;
		r->sigma_inplane_deg = std::sqrt(std::max(spin, 0.0)) / kDeg;
		r->sigma_normal_deg = std::sqrt(std::max(co.trace() - spin, 0.0)) / kDeg;
		r->sigma_pitch_mm = fix ? 0 : pitch * std::sqrt(cov(6, 6));
		// reprojection RMS, overall and per camera
		std::vector<double> cs(RIG_MAX_CAMERAS, 0.0);
		double all = 0;
		for (const Obs &ob : in) {
			const calmon_view &v = views[ob.view];
			double e = residual_norm(cams[v.camera], f, om, t, ls, v, ob.i);
			all += e * e;
			if (v.camera < RIG_MAX_CAMERAS) {
				cs[v.camera] += e * e;
				r->cam_n[v.camera]++;
			}
		}
		r->rms_px = std::sqrt(all / (double)in.size());
		for (int c = 0; c < RIG_MAX_CAMERAS; c++)
			r->cam_rms_px[c] = r->cam_n[c] ? std::sqrt(cs[c] / (double)r->cam_n[c]) : 0;
		return 0;
	} catch (const std::bad_alloc &) {
		return vt_errf(err, -ENOMEM, "monitor %s: out of memory", init->name);
	} catch (...) {
		return vt_errf(err, -VT_ELIBRARY, "monitor %s: the solver failed", init->name);
	}
}

extern "C" int calmon_view_from_map(const float *u, const float *v, size_t width, size_t height,
				    size_t stride, int camera, double turntable_deg,
				    struct calmon_view *view, struct vt_err *err)
{
	size_t n = 0;
	if (!stride)
		stride = 1;
	std::memset(view, 0, sizeof(*view));
	for (size_t y = 0; y < height; y += stride)
		for (size_t x = 0; x < width; x += stride)
			if (std::isfinite(u[y * width + x]) && std::isfinite(v[y * width + x]))
				n++;
	view->camera = camera;
	view->turntable_deg = turntable_deg;
	view->px = (double *)std::malloc((2 * n + 1) * sizeof(double));
	view->uv = (double *)std::malloc((2 * n + 1) * sizeof(double));
	if (!view->px || !view->uv) {
		calmon_view_free(view);
		return vt_errf(err, -ENOMEM, "monitor view: out of memory");
	}
	for (size_t y = 0; y < height; y += stride)
		for (size_t x = 0; x < width; x += stride) {
			size_t p = y * width + x;
			if (!std::isfinite(u[p]) || !std::isfinite(v[p]))
				continue;
			view->px[2 * view->n] = x + 0.5;
			view->px[2 * view->n + 1] = y + 0.5;
			view->uv[2 * view->n] = u[p];
			view->uv[2 * view->n + 1] = v[p];
			view->n++;
		}
	return 0;
}

extern "C" void calmon_view_free(struct calmon_view *view)
{
	std::free(view->px);
	std::free(view->uv);
	view->px = view->uv = nullptr;
	view->n = 0;
}

extern "C" void calmon_compare(const struct rig_monitor *fit, const struct rig_monitor *truth,
			       double *origin_mm, double *normal_deg, double *pitch_rel)
{
	vec3 nf = v3_norm(v3_cross(fit->v_axis, fit->u_axis));
	vec3 nt = v3_norm(v3_cross(truth->v_axis, truth->u_axis));
	*origin_mm = v3_len(v3_sub(fit->origin, truth->origin));
	double c = std::max(-1.0, std::min(1.0, v3_dot(nf, nt)));
	*normal_deg = std::atan2(v3_len(v3_cross(nf, nt)), c) / kDeg;
	*pitch_rel = fit->pitch_mm / truth->pitch_mm - 1;
}

extern "C" json_t *calmon_result_json(const struct calmon_result *r)
{
	const rig_monitor &m = r->mon;
	json_t *cams = json_array();
	for (int c = 0; c < RIG_MAX_CAMERAS; c++)
		if (r->cam_n[c])
			json_array_append_new(cams, json_pack("{s:i, s:I, s:f}", "camera", c, "points",
							      (json_int_t)r->cam_n[c], "rms_px",
							      r->cam_rms_px[c]));
	return json_pack("{s:s, s:[fff], s:[fff], s:[fff], s:[fff], s:f, s:f, s:f, s:f, s:b, s:f, "
			 "s:I, s:I, s:o}",
			 "monitor", m.name, "origin_mm", m.origin.x, m.origin.y, m.origin.z,
			 "sigma_origin_mm", r->sigma_origin_mm[0], r->sigma_origin_mm[1],
			 r->sigma_origin_mm[2], "u_axis", m.u_axis.x, m.u_axis.y, m.u_axis.z, "v_axis",
			 m.v_axis.x, m.v_axis.y, m.v_axis.z, "sigma_normal_deg", r->sigma_normal_deg,
			 "sigma_inplane_deg", r->sigma_inplane_deg, "pitch_mm", m.pitch_mm,
			 "sigma_pitch_mm", r->sigma_pitch_mm, "pitch_fixed", r->pitch_fixed,
			 "reprojection_rms_px", r->rms_px, "points", (json_int_t)r->n_used, "outliers",
			 (json_int_t)r->n_outliers, "per_camera", cams);
}
