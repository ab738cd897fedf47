// calib_ba — the joint bundle adjustment of cameras, board poses and the
// turntable frame on Ceres (calib_ba.h). C interface only; Ceres's logging is
// silenced, its failures become -VT_ENUMERIC with its own words.

extern "C" {
#include "lib/error.h"
}
#include "workers/calib_ba.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/rotation.h>

namespace {

const double kDeg = 180.0 / M_PI;

// Rotate a turntable-frame point about z by theta, then into camera c and
// through its lens. intr: fx fy cx cy k1 k2 p1 p2 k3.
template <typename T>
void project(const T *intr, const T *w, const T *C, const double *Rref, double ct, double st,
	     const T Q[3], T out[2])
{
	T L[3] = { ct * Q[0] - st * Q[1], st * Q[0] + ct * Q[1], Q[2] };
	T d[3] = { L[0] - C[0], L[1] - C[1], L[2] - C[2] };
	T r[3];
	for (int i = 0; i < 3; i++)
		r[i] = Rref[3 * i] * d[0] + Rref[3 * i + 1] * d[1] + Rref[3 * i + 2] * d[2];
	T X[3];
	ceres::AngleAxisRotatePoint(w, r, X);
	T x = X[0] / X[2], y = X[1] / X[2];
	T r2 = x * x + y * y;
	T rad = T(1.0) + r2 * (intr[4] + r2 * (intr[5] + r2 * intr[8]));
	T xd = x * rad + T(2.0) * intr[6] * x * y + intr[7] * (r2 + T(2.0) * x * x);
	T yd = y * rad + intr[6] * (r2 + T(2.0) * y * y) + T(2.0) * intr[7] * x * y;
	out[0] = intr[0] * xd + intr[2];
	out[1] = intr[1] * yd + intr[3];
}

struct BoardCost {
	double X, Y, ct, st, px, py;
	const double *Rc, *Rt;
	template <typename T>
	bool operator()(const T *intr, const T *wc, const T *C, const T *wt, const T *tt, T *res) const
	{
		T P[3];
		for (int i = 0; i < 3; i++)
			P[i] = T(Rt[3 * i] * X + Rt[3 * i + 1] * Y);
		T Q[3];
		ceres::AngleAxisRotatePoint(wt, P, Q);
		for (int i = 0; i < 3; i++)
			Q[i] += tt[i];
		T p[2];
		project(intr, wc, C, Rc, ct, st, Q, p);
		res[0] = p[0] - px;
		res[1] = p[1] - py;
		return true;
	}
};

// R = Ry(b) Rx(a) R0 applied to v.
template <typename T> void pin_rotate(const T a, const T b, const double *R0, const T v[3], T o[3])
{
	T r0[3];
	for (int i = 0; i < 3; i++)
		r0[i] = R0[3 * i] * v[0] + R0[3 * i + 1] * v[1] + R0[3 * i + 2] * v[2];
	T ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b);
	T r1[3] = { r0[0], ca * r0[1] - sa * r0[2], sa * r0[1] + ca * r0[2] };
	o[0] = cb * r1[0] + sb * r1[2];
	o[1] = r1[1];
	o[2] = -sb * r1[0] + cb * r1[2];
}

template <typename T> void pin_point(const T *pin, const double *R0, double X, double Y, T Q[3])
{
	T P[3] = { pin[4] * X, pin[4] * Y, T(0.0) }, e3[3] = { T(0.0), T(0.0), T(1.0) }, n[3];
	pin_rotate(pin[0], pin[1], R0, P, Q);
	pin_rotate(pin[0], pin[1], R0, e3, n);
	T oz = -(n[0] * pin[2] + n[1] * pin[3]) / n[2];
	Q[0] += pin[2];
	Q[1] += pin[3];
	Q[2] += oz;
}

struct PinCost {
	double X, Y, ct, st, px, py;
	const double *Rc, *R0;
	template <typename T>
	bool operator()(const T *intr, const T *wc, const T *C, const T *pin, T *res) const
	{
		T Q[3];
		pin_point(pin, R0, X, Y, Q);
		T p[2];
		project(intr, wc, C, Rc, ct, st, Q, p);
		res[0] = p[0] - px;
		res[1] = p[1] - py;
		return true;
	}
};

// R_new = exp([w]x) R_ref, row-major.
void apply_correction(const double w[3], double R[9])
{
	double E[9], out[9];
	ceres::AngleAxisToRotationMatrix(w, ceres::RowMajorAdapter3x3(E));
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			out[3 * i + j] = E[3 * i] * R[j] + E[3 * i + 1] * R[3 + j] + E[3 * i + 2] * R[6 + j];
	for (int k = 0; k < 9; k++)
		R[k] = out[k];
}


// The diagonal of (J^T J)^-1 over the free parameters (their tangent spaces), J
// robustified as Ceres's own covariance does, the blocks in the caller's order
// (all: cameras, then targets; not Problem::GetParameterBlocks's), plain loops
// in a fixed order: the same bytes for the same problem.
struct Marginals {
	std::vector<const double *> block;
	std::vector<int> col;
	std::vector<double> diag;
	// variance of tangent coordinate i of a block (the intrinsics without k3 hold 8: i < 8)
	double var(const double *b, int i) const
	{
		for (size_t k = 0; k < block.size(); k++)
			if (block[k] == b)
				return diag[(size_t)(col[k] + i)];
		return 0;
	}
};

bool marginals(ceres::Problem &prob, const std::vector<double *> &all, Marginals &mg)
{
	std::vector<double *> free_b;
	int n = 0;
	for (double *b : all) {
		if (prob.IsParameterBlockConstant(b))
			continue;
		free_b.push_back(b);
		mg.block.push_back(b);
		mg.col.push_back(n);
		n += prob.ParameterBlockTangentSize(b);
	}
	ceres::Problem::EvaluateOptions eo;
	eo.parameter_blocks = free_b;
	eo.num_threads = 1;
	ceres::CRSMatrix J;
	if (n <= 0 || !prob.Evaluate(eo, nullptr, nullptr, nullptr, &J) || J.num_cols != n)
		return false;
	const size_t N = (size_t)n;
	std::vector<double> A(N * N, 0.0);
	for (int r = 0; r < J.num_rows; r++)
		for (int a = J.rows[(size_t)r]; a < J.rows[(size_t)r + 1]; a++)
			for (int b = J.rows[(size_t)r]; b < J.rows[(size_t)r + 1]; b++) {
				size_t i = (size_t)J.cols[(size_t)a], j = (size_t)J.cols[(size_t)b];
				if (i >= j)
					A[i * N + j] += J.values[(size_t)a] * J.values[(size_t)b];
			}
	// unit diagonal (Jacobi scaling), then Cholesky A = L L^T in the lower triangle
	std::vector<double> d(N);
	for (size_t i = 0; i < N; i++) {
		if (!(A[i * N + i] > 0) || !std::isfinite(A[i * N + i]))
			return false; /* a parameter no residual depends on */
		d[i] = std::sqrt(A[i * N + i]);
	}
	for (size_t i = 0; i < N; i++)
		for (size_t j = 0; j <= i; j++)
			A[i * N + j] /= d[i] * d[j];
	for (size_t j = 0; j < N; j++) {
		double v = A[j * N + j];
		for (size_t k = 0; k < j; k++)
			v -= A[j * N + k] * A[j * N + k];
		// a pivot this small: the scaled matrix's condition number is past 1e15
		if (!(v > 1e-15))
			return false;
		double l = std::sqrt(v);
		A[j * N + j] = l;
		for (size_t i = j + 1; i < N; i++) {
			double w = A[i * N + j];
			for (size_t k = 0; k < j; k++)
				w -= A[i * N + k] * A[j * N + k];
			A[i * N + j] = w / l;
		}
	}
	// (L L^T)^-1 diagonal: squared column norms of L^-1, column by column
	mg.diag.assign(N, 0.0);
	std::vector<double> y(N);
	for (size_t c = 0; c < N; c++) {
		for (size_t i = 0; i < c; i++)
			y[i] = 0;
		for (size_t i = c; i < N; i++) {
			double w = i == c ? 1.0 : 0.0;
			for (size_t k = c; k < i; k++)
				w -= A[i * N + k] * y[k];
			y[i] = w / A[i * N + i];
		}
		/* column c of L^-1 is y; (L^-T L^-1)_ii = sum_k (L^-1)_ki^2: accumulate per row k */
		for (size_t k = c; k < N; k++)
			mg.diag[c] += y[k] * y[k];
	}
	for (size_t i = 0; i < N; i++)
		mg.diag[i] /= d[i] * d[i];
	return true;
}
} // namespace

extern "C" void calib_ba_target_point(const struct calib_ba_target *t, double X, double Y,
				      double tt_deg, double out[3])
{
	double Q[3];
	if (t->kind == CALIB_BA_PIN) {
		pin_point(t->pin, t->R0, X, Y, Q);
	} else {
		for (int i = 0; i < 3; i++)
			Q[i] = t->R[3 * i] * X + t->R[3 * i + 1] * Y + t->t[i];
	}
	double c = std::cos(tt_deg / kDeg), s = std::sin(tt_deg / kDeg);
	out[0] = c * Q[0] - s * Q[1];
	out[1] = s * Q[0] + c * Q[1];
	out[2] = Q[2];
}

extern "C" int calib_ba_solve(struct calib_ba_problem *p, struct vt_err *err)
{
	size_t npin = 0;
	std::vector<size_t> cam_n(p->n_cams, 0), tgt_n(p->n_targets, 0);

	if (!p->n_cams || !p->n_targets || !p->n_obs || !(p->huber_px > 0))
		return vt_errf(err, -VT_ECONFIG, "bundle adjustment: empty problem or huber_px <= 0");
	for (size_t t = 0; t < p->n_targets; t++)
		npin += p->target[t].kind == CALIB_BA_PIN;
	if (npin != 1)
		return vt_errf(err, -VT_ECONFIG,
			       "bundle adjustment: %zu frame pins (the bottom monitor's grid), need "
			       "exactly 1: the turntable zero and origin height are not observable "
			       "from rotation alone",
			       npin);
	for (size_t i = 0; i < p->n_obs; i++) {
		const calib_ba_obs &o = p->obs[i];
		if (o.cam < 0 || (size_t)o.cam >= p->n_cams || o.target < 0 ||
		    (size_t)o.target >= p->n_targets || !std::isfinite(o.px) || !std::isfinite(o.py) ||
		    !std::isfinite(o.X) || !std::isfinite(o.Y) || !std::isfinite(o.tt_deg))
			return vt_errf(err, -VT_ECONFIG, "bundle adjustment: observation %zu is malformed",
				       i);
		cam_n[(size_t)o.cam]++;
		tgt_n[(size_t)o.target]++;
	}
	for (size_t c = 0; c < p->n_cams; c++)
		if (cam_n[c] < 20)
			return vt_errf(err, -VT_ECONFIG,
				       "bundle adjustment: camera %zu has %zu observations, need >= 20", c,
				       cam_n[c]);
	for (size_t t = 0; t < p->n_targets; t++)
		if (tgt_n[t] < 10)
			return vt_errf(err, -VT_ECONFIG,
				       "bundle adjustment: target %zu has %zu observations, need >= 10", t,
				       tgt_n[t]);

	try {
		// parameters: corrections start at zero around the caller's rotations
		std::vector<std::array<double, 3>> wc(p->n_cams, { 0, 0, 0 }), wt(p->n_targets, { 0, 0, 0 });
		std::vector<std::array<double, 9>> Rc(p->n_cams), Rt(p->n_targets);
		for (size_t c = 0; c < p->n_cams; c++)
			for (int k = 0; k < 9; k++)
				Rc[c][k] = p->cam[c].R[k];
		for (size_t t = 0; t < p->n_targets; t++)
			for (int k = 0; k < 9; k++)
				Rt[t][k] = p->target[t].R[k];

		ceres::Problem::Options po;
		ceres::Problem prob(po);
		for (size_t i = 0; i < p->n_obs; i++) {
			const calib_ba_obs &o = p->obs[i];
			calib_ba_camera &c = p->cam[o.cam];
			calib_ba_target &t = p->target[o.target];
			double th = o.tt_deg / kDeg;
			ceres::LossFunction *loss = new ceres::HuberLoss(p->huber_px);
			if (t.kind == CALIB_BA_PIN) {
				auto *f = new PinCost{ o.X, o.Y, std::cos(th), std::sin(th), o.px, o.py,
						       Rc[(size_t)o.cam].data(), t.R0 };
				prob.AddResidualBlock(
					new ceres::AutoDiffCostFunction<PinCost, 2, 9, 3, 3, 5>(f), loss,
					c.intr, wc[(size_t)o.cam].data(), c.center, t.pin);
			} else {
				auto *f = new BoardCost{ o.X, o.Y, std::cos(th), std::sin(th), o.px, o.py,
							 Rc[(size_t)o.cam].data(), Rt[(size_t)o.target].data() };
				prob.AddResidualBlock(
					new ceres::AutoDiffCostFunction<BoardCost, 2, 9, 3, 3, 3, 3>(f), loss,
					c.intr, wc[(size_t)o.cam].data(), c.center,
					wt[(size_t)o.target].data(), t.t);
			}
		}
		for (size_t c = 0; c < p->n_cams; c++)
			if (!p->cam[c].free_k3)
				prob.SetManifold(p->cam[c].intr, new ceres::SubsetManifold(9, { 8 }));

		ceres::Solver::Options so;
		so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
		so.max_num_iterations = p->max_iterations > 0 ? p->max_iterations : 200;
		so.function_tolerance = 1e-12;
		so.parameter_tolerance = 1e-12;
		so.gradient_tolerance = 1e-14;
		so.logging_type = ceres::SILENT;
		so.minimizer_progress_to_stdout = false;
		ceres::Solver::Summary sum;
		ceres::Solve(so, &prob, &sum);
		p->iterations = (int)sum.iterations.size();

		// write back: rotations absorb their corrections
		for (size_t c = 0; c < p->n_cams; c++)
			apply_correction(wc[c].data(), p->cam[c].R);
		for (size_t t = 0; t < p->n_targets; t++)
			if (p->target[t].kind == CALIB_BA_BOARD)
				apply_correction(wt[t].data(), p->target[t].R);

		// residuals per camera and target, unrobustified
		std::vector<double> cam_ss(p->n_cams, 0), tgt_ss(p->n_targets, 0);
		double ss = 0;
		for (size_t i = 0; i < p->n_obs; i++) {
			const calib_ba_obs &o = p->obs[i];
			double Q[3], px, py;
			calib_ba_target_point(&p->target[o.target], o.X, o.Y, o.tt_deg, Q);
			const calib_ba_camera &c = p->cam[o.cam];
			double zero[3] = { 0, 0, 0 }, q[2];
			project(c.intr, zero, c.center, c.R, 1.0, 0.0, Q, q);
			px = q[0] - o.px;
			py = q[1] - o.py;
			double e2 = px * px + py * py;
			cam_ss[(size_t)o.cam] += e2;
			tgt_ss[(size_t)o.target] += e2;
			ss += e2;
		}
		for (size_t c = 0; c < p->n_cams; c++) {
			p->cam[c].n_obs = cam_n[c];
			p->cam[c].rms_px = std::sqrt(cam_ss[c] / (2.0 * (double)cam_n[c]));
		}
		for (size_t t = 0; t < p->n_targets; t++) {
			p->target[t].n_obs = tgt_n[t];
			p->target[t].rms_px = std::sqrt(tgt_ss[t] / (2.0 * (double)tgt_n[t]));
		}
		double m = 2.0 * (double)p->n_obs, n = (double)prob.NumParameters();
		for (size_t c = 0; c < p->n_cams; c++)
			n -= p->cam[c].free_k3 ? 0 : 1;
		p->rms_px = std::sqrt(ss / m);
		p->sigma_px = m > n ? std::sqrt(ss / (m - n)) : 0;

		if (sum.termination_type != ceres::CONVERGENCE)
			return vt_errf(err, -VT_ENUMERIC, "bundle adjustment: no convergence: %s",
				       sum.message.c_str());

		// The parameters' covariance, (J^T J)^-1 at the solution: our own Cholesky in plain
		// loops, not ceres::Covariance, whose values (DENSE_SVD and SPARSE_QR alike) changed in
		// the 11th digit with the process's memory layout (a longer environment gave another
		// rig.json for the same set), so a resumed calibration's rig.json was not the same bytes.
		Marginals mg;
		std::vector<double *> order;
		for (size_t c = 0; c < p->n_cams; c++) {
			order.push_back(p->cam[c].intr);
			order.push_back(wc[c].data());
			order.push_back(p->cam[c].center);
		}
		for (size_t t = 0; t < p->n_targets; t++) {
			if (p->target[t].kind == CALIB_BA_PIN) {
				order.push_back(p->target[t].pin);
			} else {
				order.push_back(wt[t].data());
				order.push_back(p->target[t].t);
			}
		}
		if (!(p->covariance_ok = marginals(prob, order, mg)))
			return vt_errf(err, -VT_ENUMERIC,
				       "bundle adjustment: the covariance is rank deficient: some "
				       "parameter is not observable from these views (all board poses "
				       "coplanar? a camera seeing one pose only?)");
		double s2 = p->sigma_px * p->sigma_px;
		for (size_t c = 0; c < p->n_cams; c++) {
			calib_ba_camera &k = p->cam[c];
			for (int i = 0; i < 9; i++) /* k3 held (not free_k3): no column, sd 0 */
				k.sd_intr[i] = i == 8 && !k.free_k3
						       ? 0
						       : std::sqrt(std::fmax(0, mg.var(k.intr, i) * s2));
			for (int i = 0; i < 3; i++)
				k.sd_rot_deg[i] = std::sqrt(std::fmax(0, mg.var(wc[c].data(), i) * s2)) * kDeg;
			for (int i = 0; i < 3; i++)
				k.sd_center[i] = std::sqrt(std::fmax(0, mg.var(k.center, i) * s2));
		}
		for (size_t t = 0; t < p->n_targets; t++) {
			calib_ba_target &g = p->target[t];
			if (g.kind == CALIB_BA_PIN) {
				for (int i = 0; i < 5; i++)
					g.sd[i] = std::sqrt(std::fmax(0, mg.var(g.pin, i) * s2)) * (i < 2 ? kDeg : 1);
				g.sd[5] = 0;
			} else {
				for (int i = 0; i < 3; i++)
					g.sd[i] = std::sqrt(std::fmax(0, mg.var(wt[t].data(), i) * s2)) * kDeg;
				for (int i = 0; i < 3; i++)
					g.sd[3 + i] = std::sqrt(std::fmax(0, mg.var(g.t, i) * s2));
			}
		}
	} catch (const std::exception &e) {
		return vt_errf(err, -VT_ENUMERIC, "bundle adjustment: %s", e.what());
	}
	return 0;
}
