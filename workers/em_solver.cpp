// em_solver — Ceres TinySolver shim for the environment-matte sweep model
// (see em_solver.h for the model and the parameterisation). C interface only;
// nothing here prints, throws past the boundary, or touches global state.

#include "workers/em_solver.h"

#include <algorithm>
#include <cmath>
#include <new>
#include <vector>

#include <ceres/tiny_solver.h>

#include "lib/error.h"

namespace {

struct Mom {
	double E, V;            // mean and variance of the pixel centres under the marginal
	double dE_dm, dE_dl, dV_dm, dV_dl;
};

struct LobeGeom {
	double A, mu, mv;
	double suu, svv, suv;         // Sigma (without the pixel box)
	double dsuu_dlu, dsvv_dlv;    // d Sigma_uu / d lu, d Sigma_vv / d lv
	double dsuv_dlu, dsuv_dlv, dsuv_drc;
	Mom mu_, mv_;                 // discrete moments along u and v
};

double npdf(double z) { return 0.3989422804014327 * std::exp(-0.5 * z * z); }
double ncdf(double z) { return 0.5 * std::erfc(-z * M_SQRT1_2); }

// Moments of the pixel centres (i + 0.5) weighted by the mass of N(m, s^2) in
// each pixel [i, i+1) of [0, L). For s >= 1 these are m and s^2 + 1/12 to 1e-8
// (Sheppard); below, the exact sums, which is what a sweep of pixel-constant
// stripes sees of a lobe narrower than a pixel.
Mom moments(double m, double s, bool clamped, double L)
{
	Mom r;
	if (s >= 1.0) {
		r.E = m;
		r.V = s * s + EMS_BOX_VAR;
		r.dE_dm = 1;
		r.dE_dl = 0;
		r.dV_dm = 0;
		r.dV_dl = clamped ? 0 : 2 * s * s;
		return r;
	}
	long i0 = (long)std::floor(m - 6 * s), i1 = (long)std::floor(m + 6 * s);
	i0 = std::max(i0, 0L);
	i1 = std::min(i1, (long)L - 1);
	double M = 0, S1 = 0, S2 = 0, dM = 0, dS1 = 0, dS2 = 0, lM = 0, lS1 = 0, lS2 = 0;
	/* each pixel boundary's CDF and density once; upper tails where z > 0 */
	double a = (i0 - m) / s, pa = npdf(a), qa = a > 0 ? ncdf(-a) : ncdf(a);
	for (long i = i0; i <= i1; i++) {
		double b = (i + 1 - m) / s, pb = npdf(b), qb = b > 0 ? ncdf(-b) : ncdf(b);
		double mi;
		if (a > 0)
			mi = qa - qb; /* both upper tails */
		else if (b <= 0)
			mi = qb - qa; /* both lower tails */
		else
			mi = 1 - qa - qb;
		double dm = (pa - pb) / s, dl = a * pa - b * pb, c = i + 0.5;
		a = b, pa = pb, qa = qb;
		M += mi, S1 += mi * c, S2 += mi * c * c;
		dM += dm, dS1 += dm * c, dS2 += dm * c * c;
		lM += dl, lS1 += dl * c, lS2 += dl * c * c;
	}
	if (!(M > 1e-9)) { // off the monitor: the continuous moments
		r.E = m;
		r.V = s * s + EMS_BOX_VAR;
		r.dE_dm = 1;
		r.dE_dl = r.dV_dm = 0;
		r.dV_dl = clamped ? 0 : 2 * s * s;
		return r;
	}
	r.E = S1 / M;
	double Q = S2 / M;
	r.V = std::max(Q - r.E * r.E, 0.0);
	r.dE_dm = (dS1 - r.E * dM) / M;
	r.dE_dl = (lS1 - r.E * lM) / M;
	r.dV_dm = (dS2 - Q * dM) / M - 2 * r.E * r.dE_dm;
	r.dV_dl = (lS2 - Q * lM) / M - 2 * r.E * r.dE_dl;
	if (clamped)
		r.dE_dl = r.dV_dl = 0;
	return r;
}

LobeGeom geom(const double *x, double W, double H)
{
	LobeGeom g;
	double lu = std::min(std::max(x[3], EMS_LOG_SIGMA_MIN), EMS_LOG_SIGMA_MAX);
	double lv = std::min(std::max(x[4], EMS_LOG_SIGMA_MIN), EMS_LOG_SIGMA_MAX);
	double rc = std::min(std::max(x[5], -8.0), 8.0);
	bool clu = lu != x[3], clv = lv != x[4], crc = rc != x[5];
	double eu = std::exp(lu), ev = std::exp(lv), t = std::tanh(rc);
	g.A = x[0];
	g.mu = x[1];
	g.mv = x[2];
	g.suu = eu * eu;
	g.svv = ev * ev;
	g.suv = t * eu * ev;
	g.dsuu_dlu = clu ? 0 : 2 * g.suu;
	g.dsvv_dlv = clv ? 0 : 2 * g.svv;
	g.dsuv_dlu = clu ? 0 : g.suv;
	g.dsuv_dlv = clv ? 0 : g.suv;
	g.dsuv_drc = crc ? 0 : (1 - t * t) * eu * ev;
	g.mu_ = moments(g.mu, eu, clu, W);
	g.mv_ = moments(g.mv, ev, clv, H);
	return g;
}

// Normal CDF for the edge truncation factor: erfc by the Chebyshev fit of
// Numerical Recipes (fractional error < 1.2e-7, one exp), several times faster
// than libm's and far below the truncation model's own error (~1e-3).
double phi(double z)
{
	double x = -z * M_SQRT1_2, ax = std::fabs(x);
	if (ax > 27)
		return x > 0 ? 0.0 : 1.0;
	double t = 1 / (1 + 0.5 * ax);
	double e = t * std::exp(-ax * ax - 1.26551223 +
				t * (1.00002368 +
				     t * (0.37409196 +
					  t * (0.09678418 +
					       t * (-0.18628806 +
						    t * (0.27886807 +
							 t * (-1.13520398 +
							      t * (1.48851587 +
								   t * (-0.82215223 + t * 0.17087277)))))))));
	return 0.5 * (x >= 0 ? e : 2 - e);
}

// Interval [w0, w1] of w with p + w e inside [0, W] x [0, H]; false if empty.
bool clip_line(double pu, double pv, double eu, double ev, double W, double H, double *w0,
	       double *w1)
{
	double lo = -INFINITY, hi = INFINITY;
	const double p[2] = { pu, pv }, e[2] = { eu, ev }, L[2] = { W, H };
	for (int i = 0; i < 2; i++) {
		if (std::fabs(e[i]) < 1e-12) {
			if (p[i] < 0 || p[i] > L[i])
				return false;
			continue;
		}
		double a = -p[i] / e[i], b = (L[i] - p[i]) / e[i];
		if (a > b)
			std::swap(a, b);
		lo = std::max(lo, a);
		hi = std::min(hi, b);
	}
	*w0 = lo;
	*w1 = hi;
	return lo < hi;
}

// Mass of the product lobe x stripe inside the monitor [0, W] x [0, H]. The
// product is narrow across the stripe (t, along d) and wide along it (w, along
// e = d rotated): axis-aligned stripes use the separable erf product (exact
// up to the product's small t-w correlation); oblique stripes integrate over t
// by 5-point Gauss–Hermite and over w exactly by clipping each line to the monitor.
double inside(const LobeGeom &g, const ems_sweep &sw, double T2, double r, double W, double H)
{
	double su = g.suu + EMS_BOX_VAR, sv = g.svv + EMS_BOX_VAR, suv = g.suv;
	double ku = su * sw.du + suv * sw.dv, kv = suv * sw.du + sv * sw.dv;
	double mu = g.mu - ku * r / T2, mv = g.mv - kv * r / T2;
	double Suu = su - ku * ku / T2, Svv = sv - kv * kv / T2, Suv = suv - ku * kv / T2;
	if (std::fabs(sw.du) < 1e-9 || std::fabs(sw.dv) < 1e-9) {
		double pu = std::sqrt(std::max(Suu, 1e-12)), pv = std::sqrt(std::max(Svv, 1e-12));
		double fu = phi((W - mu) / pu) - phi(-mu / pu);
		double fv = phi((H - mv) / pv) - phi(-mv / pv);
		return std::max(fu, 0.0) * std::max(fv, 0.0);
	}
	double du = sw.du, dv = sw.dv, eu = -dv, ev = du;
	double Stt = du * du * Suu + 2 * du * dv * Suv + dv * dv * Svv;
	double Sww = eu * eu * Suu + 2 * eu * ev * Suv + ev * ev * Svv;
	double Stw = du * eu * Suu + (du * ev + dv * eu) * Suv + dv * ev * Svv;
	Stt = std::max(Stt, 1e-12);
	double st = std::sqrt(Stt), beta = Stw / Stt;
	double sw_t = std::sqrt(std::max(Sww - Stw * beta, 1e-12));
	static const double node[5] = { -2.8569700138728056, -1.3556261799742659, 0,
					1.3556261799742659, 2.8569700138728056 };
	static const double weight[5] = { 0.011257411327720691, 0.22207592200561266,
					  0.53333333333333333, 0.22207592200561266,
					  0.011257411327720691 };
	double m = 0;
	for (int i = 0; i < 5; i++) {
		double t = node[i] * st, w0, w1;
		double pu = mu + t * du, pv = mv + t * dv;
		if (!clip_line(pu, pv, eu, ev, W, H, &w0, &w1))
			continue;
		double c = beta * t;
		m += weight[i] * (phi((w1 - c) / sw_t) - phi((w0 - c) / sw_t));
	}
	return std::max(m, 0.0);
}

// Sweep k's row of lobe g's Jacobian block J (nullptr: none), from its
// response base and the product's offset r and variance T2 along (c, s).
// With truncation its own derivative is left out (LM tolerates it).
inline void jac_row(double *J, size_t n, size_t k, const LobeGeom &g, double base, double r,
		    double T2, double c, double s)
{
	if (!J)
		return;
	const Mom &U = g.mu_, &V = g.mv_;
	double gA = g.A * base;
	double dr = -r / T2;                           // d ln R / d (E.d)
	double dv = -0.5 / T2 + r * r / (2 * T2 * T2); // d ln R / d v
	J[0 * n + k] = base;
	J[1 * n + k] = gA * (dr * c * U.dE_dm + dv * c * c * U.dV_dm);
	J[2 * n + k] = gA * (dr * s * V.dE_dm + dv * s * s * V.dV_dm);
	J[3 * n + k] = gA * (dr * c * U.dE_dl + dv * (c * c * U.dV_dl + 2 * c * s * g.dsuv_dlu));
	J[4 * n + k] = gA * (dr * s * V.dE_dl + dv * (s * s * V.dV_dl + 2 * c * s * g.dsuv_dlv));
	J[5 * n + k] = gA * dv * 2 * c * s * g.dsuv_drc;
}

// Each sweep's response to each lobe (its base, truncation included) at the
// point the solver evaluated last without a Jacobian: an accepted step is
// evaluated again with the Jacobian at the same point (TinySolver's Update),
// which then takes the responses from here instead of their exp and edge
// integrals again (the same numbers: the Jacobian and predictions are equal
// to the bit).
struct BaseCache {
	bool valid = false;
	int n_lobes = 0;
	double x[2 * EMS_LOBE_PARAMS];
	std::vector<double> base; // [lobe * n + sweep]
};

// Predictions (and optionally the analytic non-edge Jacobian) of n_lobes lobes;
// cache (or nullptr): filled by an evaluation without jac, used by one with it
// at the same x.
void predict(const ems_problem *p, int n_lobes, const double *x, double *pred, double *jac,
	     bool edge, BaseCache *cache = nullptr)
{
	int np = EMS_LOBE_PARAMS * n_lobes;
	bool use = cache && jac && cache->valid && cache->n_lobes == n_lobes &&
		   std::equal(x, x + np, cache->x);
	bool fill = cache && !jac;
	size_t n = p->n;
	for (size_t k = 0; k < n; k++)
		pred[k] = 0;
	for (int l = 0; l < n_lobes; l++) {
		LobeGeom g = geom(x + EMS_LOBE_PARAMS * l, p->mon_w, p->mon_h);
		double *J = jac ? jac + (size_t)EMS_LOBE_PARAMS * l * n : nullptr;
		const Mom &U = g.mu_, &V = g.mv_;
		/* lobe near an edge: 5 sigma of Sigma + box reach outside the monitor */
		double su_ = std::sqrt(g.suu + EMS_BOX_VAR), sv_ = std::sqrt(g.svv + EMS_BOX_VAR);
		bool edge_l = edge && (g.mu - 5 * su_ < 0 || g.mu + 5 * su_ > p->mon_w ||
				       g.mv - 5 * sv_ < 0 || g.mv + 5 * sv_ > p->mon_h);
		double reach_u = 5 * su_, reach_v = 5 * sv_;
		double ku_c = g.suu + EMS_BOX_VAR, ku_s = g.suv, kv_c = g.suv, kv_s = g.svv + EMS_BOX_VAR;
		for (size_t k = 0; k < n; k++) {
			const ems_sweep &sw = p->sweep[k];
			double c = sw.du, s = sw.dv;
			double v = c * c * U.V + 2 * c * s * g.suv + s * s * V.V;
			double T2 = sw.sigma2 + v;
			double r = U.E * c + V.E * s - sw.offset_px;
			double q = r * r / (2 * T2);
			if (q > 50) { /* out of reach: no response, no derivative */
				if (J)
					for (int j = 0; j < EMS_LOBE_PARAMS; j++)
						J[(size_t)j * n + k] = 0;
				continue;
			}
			double *bc = cache ? &cache->base[(size_t)l * n + k] : nullptr;
			if (use) {
				double base = *bc;
				pred[k] += g.A * base;
				jac_row(J, n, k, g, base, r, T2, c, s);
				continue;
			}
			double base = sw.gain * std::sqrt(sw.sigma2 / T2) * std::exp(-q);
			if (edge_l) { /* the product lobe x stripe, if it reaches an edge */
				/* the product's centre and 5 sigma of its marginals (narrow
				 * across the stripe, so most sweeps of a lobe near one edge
				 * never reach it) */
				double ku = ku_c * c + ku_s * s, kv = kv_c * c + kv_s * s;
				double pu = g.mu - ku * r / T2, pv = g.mv - kv * r / T2;
				double ru = std::min(reach_u, 5 * std::sqrt(std::max(ku_c - ku * ku / T2, 0.0)));
				double rv = std::min(reach_v, 5 * std::sqrt(std::max(kv_s - kv * kv / T2, 0.0)));
				if (pu < ru || pv < rv || p->mon_w - pu < ru || p->mon_h - pv < rv)
					base *= inside(g, sw, T2, r, p->mon_w, p->mon_h);
			}
			if (fill)
				*bc = base;
			pred[k] += g.A * base;
			jac_row(J, n, k, g, base, r, T2, c, s);
		}
	}
	if (fill) {
		cache->valid = true;
		cache->n_lobes = n_lobes;
		std::copy(x, x + np, cache->x);
	}
}

// The RSS of the points the solver evaluated, summed as ems_rss sums it (the
// same residuals in the same order, so equal to the bit): refine's RSS before
// and after the solve without two more predictions. Evaluations past the
// last slot are not kept (their RSS is then computed again).
template <int P>
struct EvalMemo {
	static const int N = 40;
	int n = 0;
	double x[N][P], rss[N];
	// the RSS ems_rss would give at x, if x was evaluated
	bool find(const double *xq, double *r) const
	{
		for (int i = n - 1; i >= 0; i--)
			if (std::equal(xq, xq + P, x[i])) {
				*r = std::isfinite(rss[i]) ? rss[i] : INFINITY;
				return true;
			}
		return false;
	}
};

template <int P>
struct SweepCost {
	typedef double Scalar;
	enum { NUM_RESIDUALS = Eigen::Dynamic, NUM_PARAMETERS = P };
	const ems_problem *p = nullptr;
	double *pred = nullptr;  // n scratch
	double *pred2 = nullptr; // n scratch (numeric Jacobian)
	size_t *evals = nullptr, *jevals = nullptr;
	EvalMemo<P> *memo = nullptr;
	BaseCache *cache = nullptr;
	int NumResiduals() const { return (int)p->n; }
	bool operator()(const double *x, double *res, double *jac) const
	{
		size_t n = p->n;
		int nl = P / EMS_LOBE_PARAMS;
		++*evals;
		if (jac)
			++*jevals;
		predict(p, nl, x, pred, jac, p->edge, cache);
		bool ok = true;
		double rss = 0;
		for (size_t k = 0; k < n; k++) {
			double w = p->w ? p->w[k] : 1.0;
			res[k] = w * (pred[k] - p->y[k]);
			rss += res[k] * res[k];
			if (!std::isfinite(res[k]))
				ok = false;
		}
		if (memo && memo->n < EvalMemo<P>::N) {
			std::copy(x, x + P, memo->x[memo->n]);
			memo->rss[memo->n++] = rss;
		}
		if (jac) {
			for (int j = 0; j < P; j++)
				for (size_t k = 0; k < n; k++) {
					double w = p->w ? p->w[k] : 1.0;
					double &J = jac[(size_t)j * n + k];
					J *= w;
					if (!std::isfinite(J))
						J = 0, ok = false;
				}
		}
		return ok;
	}
};

} // namespace

struct ems_solver {
	std::vector<double> pred, pred2;
	BaseCache cache;
	size_t evals = 0, jevals = 0, solves = 0;
	ceres::TinySolver<SweepCost<EMS_LOBE_PARAMS>> s1;
	ceres::TinySolver<SweepCost<2 * EMS_LOBE_PARAMS>> s2;
};

extern "C" struct ems_solver *ems_new(size_t max_n)
{
	ems_solver *s = new (std::nothrow) ems_solver;
	if (!s)
		return nullptr;
	try {
		s->pred.resize(max_n ? max_n : 1);
		s->pred2.resize(max_n ? max_n : 1);
		s->cache.base.resize(2 * (max_n ? max_n : 1));
	} catch (...) {
		delete s;
		return nullptr;
	}
	return s;
}

extern "C" void ems_free(struct ems_solver *s) { delete s; }

extern "C" void ems_counts(const struct ems_solver *s, size_t *solves, size_t *evals,
			   size_t *jac_evals)
{
	*solves = s->solves;
	*evals = s->evals;
	*jac_evals = s->jevals;
}

extern "C" void ems_predict(const struct ems_problem *p, int n_lobes, const double *x,
			    double *pred, double *jac)
{
	predict(p, n_lobes, x, pred, jac, p->edge);
}

extern "C" void ems_moments(double m, double s, double L, double *E, double *V)
{
	Mom r = moments(m, s, false, L);
	*E = r.E;
	*V = r.V;
}

extern "C" double ems_rss(struct ems_solver *s, const struct ems_problem *p, int n_lobes,
			  const double *x)
{
	if (p->n > s->pred.size())
		return INFINITY;
	predict(p, n_lobes, x, s->pred.data(), nullptr, p->edge);
	double rss = 0;
	for (size_t k = 0; k < p->n; k++) {
		double w = p->w ? p->w[k] : 1.0, r = w * (s->pred[k] - p->y[k]);
		rss += r * r;
	}
	return std::isfinite(rss) ? rss : INFINITY;
}

template <int P, typename Solver>
static int refine(Solver &solver, ems_solver *s, const ems_problem *p, double *x, int max_iter,
		  double *rss)
{
	SweepCost<P> cost;
	EvalMemo<P> memo;
	cost.p = p;
	cost.pred = s->pred.data();
	cost.pred2 = s->pred2.data();
	cost.evals = &s->evals;
	cost.jevals = &s->jevals;
	cost.memo = &memo;
	s->cache.valid = false; /* another problem (the active set's arrays are reused) */
	cost.cache = &s->cache;
	s->solves++;
	typename Solver::Parameters xv;
	for (int j = 0; j < P; j++)
		xv[j] = x[j];
	solver.options.max_num_iterations = std::max(1, max_iter);
	solver.options.function_tolerance = p->rss_tol > 0 ? 0.5 * p->rss_tol : 1e-10; // cost = RSS / 2
	solver.options.parameter_tolerance = 1e-9;
	solver.options.gradient_tolerance = 1e-14;
	solver.options.cost_threshold = 0;
	try {
		solver.Solve(cost, &xv);
	} catch (...) {
		return -VT_ENUMERIC;
	}
	for (int j = 0; j < P; j++)
		if (!std::isfinite(xv[j]))
			return -VT_ENUMERIC;
	double before, after;
	double xn[P];
	for (int j = 0; j < P; j++)
		xn[j] = xv[j];
	if (!memo.find(x, &before))
		before = ems_rss(s, p, P / EMS_LOBE_PARAMS, x);
	if (!memo.find(xn, &after))
		after = ems_rss(s, p, P / EMS_LOBE_PARAMS, xn);
	if (!(after <= before)) { // LM never increases the cost; keep the better
		*rss = before;
		return std::isfinite(before) ? 0 : -VT_ENUMERIC;
	}
	std::copy(xn, xn + P, x);
	*rss = after;
	return 0;
}

extern "C" int ems_refine(struct ems_solver *s, const struct ems_problem *p, int n_lobes,
			  double *x, int max_iter, double *rss)
{
	if (!s || p->n > s->pred.size() || p->n == 0)
		return -VT_ERANGE;
	if (n_lobes == 1)
		return refine<EMS_LOBE_PARAMS>(s->s1, s, p, x, max_iter, rss);
	if (n_lobes == 2)
		return refine<2 * EMS_LOBE_PARAMS>(s->s2, s, p, x, max_iter, rss);
	return -VT_ERANGE;
}
