#include "workers/em_start.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <string.h>

#include "workers/em_solver.h"

/* Solve the 3x3 system A x = b (Gaussian elimination, partial pivoting). */
bool em_solve3(double A[3][3], double b[3], double x[3])
{
	int p[3] = { 0, 1, 2 };
	for (int c = 0; c < 3; c++) {
		int best = c;
		for (int r = c + 1; r < 3; r++)
			if (fabs(A[p[r]][c]) > fabs(A[p[best]][c]))
				best = r;
		int t = p[c];
		p[c] = p[best];
		p[best] = t;
		if (!(fabs(A[p[c]][c]) > 1e-300))
			return false;
		for (int r = c + 1; r < 3; r++) {
			double f = A[p[r]][c] / A[p[c]][c];
			for (int k = c; k < 3; k++)
				A[p[r]][k] -= f * A[p[c]][k];
			b[p[r]] -= f * b[p[c]];
		}
	}
	for (int c = 2; c >= 0; c--) {
		double s = b[p[c]];
		for (int k = c + 1; k < 3; k++)
			s -= A[p[c]][k] * x[k];
		x[c] = s / A[p[c]][c];
	}
	return isfinite(x[0]) && isfinite(x[1]) && isfinite(x[2]);
}

/*
 * Fit a Gaussian in the offset to samples [lo, hi] of a group (t = offsets,
 * y = responses): Guo's weighted log-parabola; falls back to the peak sample.
 */
static struct em_peak fit_peak(const double *t, const double *y, size_t m, size_t lo, size_t hi,
				size_t ip, double sigma2)
{
	struct em_peak pk = { t[ip], sigma2 + EMS_BOX_VAR + 0.25, y[ip] };
	if (hi - lo < 2) { /* widen to the neighbours */
		if (lo > 0)
			lo--;
		if (hi + 1 < m)
			hi++;
	}
	if (hi - lo < 2)
		return pk;
	double sc = sqrt(sigma2), A[3][3] = { { 0 } }, b[3] = { 0 }, x[3];
	double floor = 1e-4 * y[ip];
	for (size_t i = lo; i <= hi; i++) {
		double yi = y[i] > floor ? y[i] : floor;
		double ti = (t[i] - t[ip]) / sc, w2 = yi * yi, ly = log(yi);
		double pw[5] = { 1, ti, ti * ti, ti * ti * ti, ti * ti * ti * ti };
		for (int r = 0; r < 3; r++) {
			for (int c = 0; c < 3; c++)
				A[r][c] += w2 * pw[r + c];
			b[r] += w2 * ly * pw[r];
		}
	}
	if (!em_solve3(A, b, x) || !(x[2] < 0))
		return pk;
	double V = -1 / (2 * x[2]), mu = -x[1] / (2 * x[2]);
	if (!(fabs(mu) < 3 * sqrt(V) + 3))
		return pk; /* vertex far from the data: not trustworthy */
	pk.m = t[ip] + mu * sc;
	pk.V = fmax(V * sigma2, 0.5 * sigma2);
	pk.h = exp(x[0] + x[1] * mu + x[2] * mu * mu);
	if (!isfinite(pk.h) || pk.h > 4 * y[ip])
		pk.h = y[ip];
	return pk;
}

/* Up to two peaks of group g of responses y (weights w). */
int em_group_peaks(const struct em_sweepset *ss, size_t g, const double *y, const double *w,
		   double noise, double *tbuf, double *ybuf, struct em_gpeaks *out)
{
	size_t m = 0;
	out->n = 0;
	for (size_t i = ss->group_start[g]; i < ss->group_start[g + 1]; i++) {
		size_t k = ss->order[i];
		if (w[k] > 0) {
			tbuf[m] = ss->sweep[k].offset_px;
			ybuf[m] = y[k];
			m++;
		}
	}
	if (m == 0)
		return 0;
	double sigma2 = ss->sweep[ss->order[ss->group_start[g]]].sigma2;
	size_t lo[2], hi[2];
	for (int pass = 0; pass < 2; pass++) {
		size_t ip = SIZE_MAX;
		double best = 3 * noise;
		if (pass == 1)
			best = fmax(best, 0.05 * out->p[0].h);
		for (size_t i = 0; i < m; i++) {
			if (pass == 1 && i + 1 >= lo[0] && i <= hi[0] + 1)
				continue;
			if (pass == 1 && ((i > 0 && ybuf[i - 1] > ybuf[i]) ||
					  (i + 1 < m && ybuf[i + 1] > ybuf[i])))
				continue;
			if (ybuf[i] > best)
				best = ybuf[i], ip = i;
		}
		if (ip == SIZE_MAX)
			break;
		double thr = 0.1 * ybuf[ip];
		size_t a = ip, b = ip;
		while (a > 0 && ybuf[a - 1] > thr && ybuf[a - 1] <= ybuf[a] + noise)
			a--;
		while (b + 1 < m && ybuf[b + 1] > thr && ybuf[b + 1] <= ybuf[b] + noise)
			b++;
		lo[pass] = a;
		hi[pass] = b;
		out->p[pass] = fit_peak(tbuf, ybuf, m, a, b, ip, sigma2);
		out->n = pass + 1;
	}
	return out->n;
}

/* Centre (least squares over the groups' means) for one peak choice per group. */
static bool solve_centre(const struct em_sweepset *ss, const struct em_gpeaks *gp,
			 const int *choice, double mu[2], double *incons)
{
	double M[2][2] = { { 0 } }, b[2] = { 0 }, sw = 0;
	for (size_t g = 0; g < ss->n_groups; g++) {
		if (!gp[g].n)
			continue;
		const struct ems_sweep *s = &ss->sweep[ss->order[ss->group_start[g]]];
		const struct em_peak *p = &gp[g].p[choice[g]];
		double w = p->h;
		M[0][0] += w * s->du * s->du;
		M[0][1] += w * s->du * s->dv;
		M[1][1] += w * s->dv * s->dv;
		b[0] += w * p->m * s->du;
		b[1] += w * p->m * s->dv;
		sw += w;
	}
	double det = M[0][0] * M[1][1] - M[0][1] * M[0][1];
	if (!(sw > 0) || !(det > 1e-6 * sw * sw))
		return false;
	mu[0] = (M[1][1] * b[0] - M[0][1] * b[1]) / det;
	mu[1] = (M[0][0] * b[1] - M[0][1] * b[0]) / det;
	double e = 0;
	for (size_t g = 0; g < ss->n_groups; g++) {
		if (!gp[g].n)
			continue;
		const struct ems_sweep *s = &ss->sweep[ss->order[ss->group_start[g]]];
		const struct em_peak *p = &gp[g].p[choice[g]];
		double r = mu[0] * s->du + mu[1] * s->dv - p->m;
		e += p->h * r * r;
	}
	*incons = e / sw;
	return true;
}

/*
 * (mu, log s) whose pixel-centre moments (ems_moments) best match E and V,
 * from a table over the position of mu inside its pixel (64 steps) and s
 * (32 steps, 0.05..1 px, log-spaced), built once: the map is flat inside a
 * pixel for small s, which is why the solver alone does not find it.
 */
#define INV_NF 64
#define INV_NS 32
static double inv_E[INV_NS][INV_NF], inv_V[INV_NS][INV_NF];
static pthread_once_t inv_once = PTHREAD_ONCE_INIT;

static double inv_sigma(int i)
{
	return 0.05 * pow(20.0, (double)i / (INV_NS - 1));
}

static void inv_build(void)
{
	for (int i = 0; i < INV_NS; i++)
		for (int j = 0; j < INV_NF; j++) {
			double m = 100 + (j + 0.5) / INV_NF, e, v;
			ems_moments(m, inv_sigma(i), 1e9, &e, &v);
			inv_E[i][j] = e - 100;
			inv_V[i][j] = v;
		}
}

static void invert_moments(double E, double V, double L, double *mu, double *ls)
{
	pthread_once(&inv_once, inv_build);
	double n = floor(E), best = INFINITY, bm = E, bs = 0.3;
	int bk = 0, bi = 0, bj = 0;
	/* coarse (every 2nd sigma, every 4th position), then the neighbourhood */
	for (int pass = 0; pass < 2; pass++)
		for (int k = -1; k <= 1; k++) {
			int i0 = 0, i1 = INV_NS - 1, j0 = 0, j1 = INV_NF - 1, si = 2, sj = 4;
			if (pass) {
				if (k != bk)
					continue;
				i0 = bi - 2, i1 = bi + 2, j0 = bj - 4, j1 = bj + 4, si = sj = 1;
				i0 = i0 < 0 ? 0 : i0, i1 = i1 >= INV_NS ? INV_NS - 1 : i1;
			}
			for (int i = i0; i <= i1; i += si)
				for (int jj = j0; jj <= j1; jj += sj) {
					int j = pass ? (jj + INV_NF) % INV_NF : jj;
					int kk = pass ? k + (jj < 0 ? -1 : jj >= INV_NF ? 1 : 0) : k;
					double de = n + kk + inv_E[i][j] - E, dv = inv_V[i][j] - V;
					double d = de * de + dv * dv;
					if (d < best) {
						best = d;
						bm = n + kk + (j + 0.5) / INV_NF;
						bs = inv_sigma(i);
						if (!pass)
							bk = k, bi = i, bj = j;
					}
				}
		}
	(void)L;
	*mu = bm;
	*ls = log(bs);
}

/* Lobe parameters from one peak choice per group; false if not determined. */
static bool lobe_from_peaks(const struct em_sweepset *ss, const struct em_gpeaks *gp,
			    const int *choice, double *x, double *incons)
{
	double mu[2];
	if (!solve_centre(ss, gp, choice, mu, incons))
		return false;
	double A[3][3] = { { 0 } }, b[3] = { 0 }, c[3], amp = 0, sh = 0;
	for (size_t g = 0; g < ss->n_groups; g++) {
		if (!gp[g].n)
			continue;
		const struct ems_sweep *s = &ss->sweep[ss->order[ss->group_start[g]]];
		const struct em_peak *p = &gp[g].p[choice[g]];
		double r[3] = { s->du * s->du, 2 * s->du * s->dv, s->dv * s->dv };
		double v = p->V - s->sigma2 - EMS_BOX_VAR;
		for (int i = 0; i < 3; i++) {
			for (int j = 0; j < 3; j++)
				A[i][j] += r[i] * r[j];
			b[i] += r[i] * v;
		}
		amp += p->h * p->h * sqrt(p->V / s->sigma2) / s->gain;
		sh += p->h;
	}
	double tr = A[0][0] + A[1][1] + A[2][2];
	A[0][0] += 1e-9 * tr;
	A[1][1] += 1e-6 * tr;
	A[2][2] += 1e-9 * tr;
	if (!em_solve3(A, b, c))
		c[0] = c[2] = 1, c[1] = 0;
	x[0] = amp / sh;
	x[1] = mu[0];
	x[2] = mu[1];
	em_params_from_cov(c[0], c[2], c[1], x);
	/* narrow along an axis: the estimates are pixel-centre moments; invert them */
	for (int ax = 0; ax < 2; ax++) {
		double Vd = c[ax == 0 ? 0 : 2] + EMS_BOX_VAR;
		if (Vd < 1.0) {
			invert_moments(mu[ax], Vd, ax == 0 ? ss->mon_w : ss->mon_h, &x[1 + ax],
				       &x[3 + ax]);
			x[5] = 0;
		}
	}
	return isfinite(x[0]) && x[0] > 0;
}

/* One lobe from the mean and variance of each group's positive responses yv (weights wt). */
bool em_moments_lobe(const struct em_sweepset *ss, const double *yv, const double *wt, double *x)
{
	struct em_gpeaks gp[EM_MAX_GROUPS];
	int choice[EM_MAX_GROUPS] = { 0 };
	for (size_t g = 0; g < ss->n_groups; g++) {
		double s0 = 0, s1 = 0, s2 = 0, mx = 0;
		for (size_t i = ss->group_start[g]; i < ss->group_start[g + 1]; i++) {
			size_t k = ss->order[i];
			double y = wt[k] > 0 && yv[k] > 0 ? yv[k] : 0, t = ss->sweep[k].offset_px;
			s0 += y, s1 += y * t, s2 += y * t * t, mx = fmax(mx, y);
		}
		gp[g].n = 0;
		if (!(s0 > 0))
			continue;
		double m = s1 / s0, V = fmax(s2 / s0 - m * m, 0);
		double sig2 = ss->sweep[ss->order[ss->group_start[g]]].sigma2;
		gp[g].n = 1;
		gp[g].p[0].m = m;
		gp[g].p[0].V = fmax(V, sig2 + EMS_BOX_VAR + EM_VAR_FLOOR);
		gp[g].p[0].h = mx;
	}
	double inc;
	return lobe_from_peaks(ss, gp, choice, x, &inc);
}

/* Best-agreeing peak choice (lobe A) and its complement (lobe B, if different). */
int em_start_lobes(const struct em_sweepset *ss, const struct em_gpeaks *gp, double *xa,
		   double *xb)
{
	int choice[EM_MAX_GROUPS] = { 0 }, best[EM_MAX_GROUPS] = { 0 }, two[EM_MAX_GROUPS], n2 = 0;
	double best_e = INFINITY, best_h = 0;
	for (size_t g = 0; g < ss->n_groups; g++)
		if (gp[g].n == 2 && n2 < 8)
			two[n2++] = (int)g;
	for (unsigned m = 0; m < (1u << n2); m++) {
		double mu[2], e, h = 0;
		for (int i = 0; i < n2; i++)
			choice[two[i]] = (m >> i) & 1;
		if (!solve_centre(ss, gp, choice, mu, &e))
			continue;
		for (size_t g = 0; g < ss->n_groups; g++)
			if (gp[g].n)
				h += gp[g].p[choice[g]].h;
		/* agreement first (to a pixel), then the stronger lobe */
		if (e < best_e - 1 || (e < best_e + 1 && h > best_h)) {
			best_e = fmin(e, best_e);
			best_h = h;
			memcpy(best, choice, sizeof(best));
		}
	}
	double inc;
	if (!isfinite(best_e) || !lobe_from_peaks(ss, gp, best, xa, &inc))
		return 0;
	if (!n2)
		return 1;
	for (size_t g = 0; g < ss->n_groups; g++)
		choice[g] = gp[g].n == 2 ? !best[g] : 0;
	if (!lobe_from_peaks(ss, gp, choice, xb, &inc))
		return 1;
	return 2;
}
