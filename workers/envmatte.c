#include "workers/envmatte.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "lib/exrio.h"
#include "lib/log.h"
#include "lib/parallel.h"
#include "lib/rig.h"
#include "workers/hdr.h"
#include <stdio.h>

#define VAR_FLOOR 0.0025        /* px^2: sigma 0.05, the solver's lower clamp */
#define MIN_VALID 8             /* usable sweeps below which a pixel is unfittable */
#define MAX_GROUPS 16
#define EDGE_MODEL_REL 2e-3    /* relative accuracy of the monitor-edge truncation model */
/* active sweeps: the lobe's centre within sqrt(ACTIVE_K2) response sigmas (the
 * lobe's variance inflated 4x, plus 2 px) of the stripe, then 2 more sweeps each
 * side along each group: 4+ sigmas of the response, relative weight < 1e-4 */
#define ACTIVE_K2 16
/* one peak lobe leaving more than this of the energy unexplained is compared
 * with the broad lobe of the responses' moments */
#define MESSY_REL 0.05
/* one lobe leaving more than this of the energy unexplained: a hard pixel,
 * given the two-lobe starts with a broad remainder and 3 x max_iter */
#define BROAD_REL 1e-3

const char *const em_channel_names[EM_CHANNELS] = {
	"g0.aR", "g0.aG", "g0.aB", "g0.u", "g0.v", "g0.smaj", "g0.smin", "g0.theta",
	"g1.aR", "g1.aG", "g1.aB", "g1.u", "g1.v", "g1.smaj", "g1.smin", "g1.theta",
	"residual", "count", "Du", "Dv", "FR", "FG", "FB",
};

void em_opts_default(struct em_opts *o)
{
	memset(o, 0, sizeof(*o));
	o->max_iter = 10;
	o->rss_tol = 0.05;
	o->max_lobes = 2;
	o->noise_rel = 1.5e-4;
	o->noise_abs = 1e-5;
	o->dark = 1e-4;
	o->try2_rel = 1e-4;
	o->min_amp_frac = 0.02;
	o->active_set = true;
	o->threads = 0;
	o->sweep_step = 1;
	o->dir_mask = 0;
	o->split_direct = false;
}

/* ---- sweep sets ---------------------------------------------------------- */

static const struct em_sweepset *sort_ss_;
static int cmp_offset(const void *a, const void *b)
{
	double x = sort_ss_->sweep[*(const size_t *)a].offset_px;
	double y = sort_ss_->sweep[*(const size_t *)b].offset_px;
	return x < y ? -1 : x > y;
}

void em_sweepset_free(struct em_sweepset *ss)
{
	if (!ss)
		return;
	free(ss->sweep);
	free(ss->group_start);
	free(ss->order);
	memset(ss, 0, sizeof(*ss));
}

int em_sweepset_init(struct em_sweepset *ss, const struct ems_sweep *sw, size_t n,
		     double mon_w, double mon_h, struct vt_err *err)
{
	size_t gid_n = 0, *gid = NULL;
	double gd[MAX_GROUPS][3];
	int rc = 0;

	memset(ss, 0, sizeof(*ss));
	if (n < 4)
		return vt_errf(err, -VT_EMISSING, "envmatte: %zu sweeps; at least 4 needed", n);
	if (!(mon_w > 0 && mon_h > 0 && isfinite(mon_w) && isfinite(mon_h)))
		return vt_errf(err, -VT_ERANGE, "envmatte: monitor size %gx%g", mon_w, mon_h);
	ss->sweep = malloc(n * sizeof(*ss->sweep));
	ss->order = malloc(n * sizeof(size_t));
	gid = malloc(n * sizeof(size_t));
	ss->group_start = malloc((MAX_GROUPS + 1) * sizeof(size_t));
	if (!ss->sweep || !ss->order || !gid || !ss->group_start) {
		rc = -ENOMEM;
		goto out;
	}
	memcpy(ss->sweep, sw, n * sizeof(*sw));
	ss->n = n;
	ss->mon_w = mon_w;
	ss->mon_h = mon_h;
	for (size_t k = 0; k < n; k++) {
		struct ems_sweep *s = &ss->sweep[k];
		double len = hypot(s->du, s->dv);
		if (!(fabs(len - 1) < 1e-3) || !isfinite(s->offset_px)) {
			rc = vt_errf(err, -VT_ERANGE, "envmatte: sweep %zu: direction (%g, %g) is not a unit vector",
				     k, s->du, s->dv);
			goto out;
		}
		if (!(s->sigma2 > 0) || !isfinite(s->sigma2)) {
			rc = vt_errf(err, -VT_ERANGE, "envmatte: sweep %zu: sigma must be > 0", k);
			goto out;
		}
		if (!(s->gain > 0) || !isfinite(s->gain)) {
			rc = vt_errf(err, -VT_ERANGE, "envmatte: sweep %zu: stripe colour must be > 0", k);
			goto out;
		}
		s->du /= len;
		s->dv /= len;
		size_t g;
		for (g = 0; g < gid_n; g++)
			if (fabs(gd[g][0] - s->du) < 1e-6 && fabs(gd[g][1] - s->dv) < 1e-6 &&
			    fabs(gd[g][2] - s->sigma2) <= 1e-9 * s->sigma2)
				break;
		if (g == gid_n) {
			if (gid_n == MAX_GROUPS) {
				rc = vt_errf(err, -VT_ERANGE, "envmatte: more than %d sweep directions",
					     MAX_GROUPS);
				goto out;
			}
			gd[g][0] = s->du, gd[g][1] = s->dv, gd[g][2] = s->sigma2;
			gid_n++;
		}
		gid[k] = g;
	}
	size_t pos = 0;
	for (size_t g = 0; g < gid_n; g++) {
		ss->group_start[g] = pos;
		for (size_t k = 0; k < n; k++)
			if (gid[k] == g)
				ss->order[pos++] = k;
		sort_ss_ = ss;
		qsort(ss->order + ss->group_start[g], pos - ss->group_start[g], sizeof(size_t),
		      cmp_offset);
		for (size_t i = ss->group_start[g] + 1; i < pos; i++)
			if (fabs(ss->sweep[ss->order[i]].offset_px -
				 ss->sweep[ss->order[i - 1]].offset_px) < 1e-9) {
				rc = vt_errf(err, -VT_ECONFIG,
					     "envmatte: sweeps %zu and %zu have the same direction and offset %g",
					     ss->order[i - 1], ss->order[i],
					     ss->sweep[ss->order[i]].offset_px);
				goto out;
			}
	}
	ss->group_start[gid_n] = pos;
	ss->n_groups = gid_n;
	bool crossed = false;
	for (size_t a = 0; a < gid_n; a++)
		for (size_t b = a + 1; b < gid_n; b++)
			if (fabs(gd[a][0] * gd[b][1] - gd[a][1] * gd[b][0]) > 1e-3)
				crossed = true;
	if (!crossed)
		rc = vt_errf(err, -VT_ECONFIG,
			     "envmatte: sweeps in %zu direction(s), none crossing: need two non-parallel directions",
			     gid_n);
out:
	free(gid);
	if (rc)
		em_sweepset_free(ss);
	return rc;
}

/* ---- lobe parameter conversions ------------------------------------------- */

static void sigma_of(const double *x, double *suu, double *svv, double *suv)
{
	double lu = fmin(fmax(x[3], EMS_LOG_SIGMA_MIN), EMS_LOG_SIGMA_MAX);
	double lv = fmin(fmax(x[4], EMS_LOG_SIGMA_MIN), EMS_LOG_SIGMA_MAX);
	double eu = exp(lu), ev = exp(lv);
	*suu = eu * eu;
	*svv = ev * ev;
	*suv = tanh(fmin(fmax(x[5], -8), 8)) * eu * ev;
}

static void params_from_cov(double suu, double svv, double suv, double *x)
{
	/* positive definite with eigenvalues >= VAR_FLOOR */
	double tr = 0.5 * (suu + svv), df = 0.5 * (suu - svv);
	double rad = sqrt(df * df + suv * suv);
	double l1 = tr + rad, l2 = tr - rad, th = 0.5 * atan2(2 * suv, suu - svv);
	double c = cos(th), s = sin(th);
	l1 = fmin(fmax(l1, VAR_FLOOR), exp(2 * EMS_LOG_SIGMA_MAX));
	l2 = fmin(fmax(l2, VAR_FLOOR), l1);
	suu = l1 * c * c + l2 * s * s;
	svv = l1 * s * s + l2 * c * c;
	suv = (l1 - l2) * c * s;
	x[3] = 0.5 * log(suu);
	x[4] = 0.5 * log(svv);
	double r = suv / sqrt(suu * svv);
	r = fmin(fmax(r, -0.9999), 0.9999);
	x[5] = atanh(r);
}

void em_lobe_from_params(const double *x, struct em_lobe *l)
{
	double suu, svv, suv;
	sigma_of(x, &suu, &svv, &suv);
	double tr = 0.5 * (suu + svv), df = 0.5 * (suu - svv);
	double rad = sqrt(df * df + suv * suv);
	l->u = x[1];
	l->v = x[2];
	l->sigma_major = sqrt(fmax(tr + rad, VAR_FLOOR));
	l->sigma_minor = sqrt(fmax(tr - rad, VAR_FLOOR));
	if (l->sigma_minor > l->sigma_major)
		l->sigma_minor = l->sigma_major;
	l->theta = 0.5 * atan2(2 * suv, suu - svv);
	if (l->theta <= -M_PI / 2)
		l->theta += M_PI;
}

void em_params_from_lobe(const struct em_lobe *l, double A, double *x)
{
	double c = cos(l->theta), s = sin(l->theta);
	double a2 = l->sigma_major * l->sigma_major, b2 = l->sigma_minor * l->sigma_minor;
	x[0] = A;
	x[1] = l->u;
	x[2] = l->v;
	params_from_cov(a2 * c * c + b2 * s * s, a2 * s * s + b2 * c * c, (a2 - b2) * c * s, x);
}

/* ---- per-pixel fit --------------------------------------------------------- */

struct peak {
	double m, V, h; /* response mean (px along d), variance (px^2), height */
};

struct gpeaks {
	int n;
	struct peak p[2];
};

struct em_work {
	struct ems_solver *solver;
	size_t n;
	double *ysum, *w, *pred, *basis, *tmp;
	double *yact, *wact;
	struct ems_sweep *sact;
	unsigned char *mark;
	size_t n_try2;          /* pixels where a second lobe was tried */
};

void em_work_free(struct em_work *w)
{
	if (!w)
		return;
	ems_free(w->solver);
	free(w->ysum);
	free(w->w);
	free(w->pred);
	free(w->basis);
	free(w->tmp);
	free(w->yact);
	free(w->wact);
	free(w->sact);
	free(w->mark);
	free(w);
}

struct em_work *em_work_new(const struct em_sweepset *ss)
{
	struct em_work *w = calloc(1, sizeof(*w));
	size_t n = ss->n ? ss->n : 1;
	if (!w)
		return NULL;
	w->n = n;
	w->solver = ems_new(n);
	w->ysum = malloc(n * sizeof(double));
	w->w = malloc(n * sizeof(double));
	w->pred = malloc(n * sizeof(double));
	w->basis = malloc(2 * n * sizeof(double));
	w->tmp = malloc(2 * n * sizeof(double));
	w->yact = malloc(n * sizeof(double));
	w->wact = malloc(n * sizeof(double));
	w->sact = malloc(n * sizeof(struct ems_sweep));
	w->mark = malloc(n);
	if (!w->solver || !w->ysum || !w->w || !w->pred || !w->basis || !w->tmp || !w->yact ||
	    !w->wact || !w->sact || !w->mark) {
		em_work_free(w);
		return NULL;
	}
	return w;
}

/* Solve the 3x3 system A x = b (Gaussian elimination, partial pivoting). */
static bool solve3(double A[3][3], double b[3], double x[3])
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
static struct peak fit_peak(const double *t, const double *y, size_t m, size_t lo, size_t hi,
			    size_t ip, double sigma2)
{
	struct peak pk = { t[ip], sigma2 + EMS_BOX_VAR + 0.25, y[ip] };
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
	if (!solve3(A, b, x) || !(x[2] < 0))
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
static int group_peaks(const struct em_sweepset *ss, size_t g, const double *y, const double *w,
		       double noise, double *tbuf, double *ybuf, struct gpeaks *out)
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
static bool solve_centre(const struct em_sweepset *ss, const struct gpeaks *gp,
			 const int *choice, double mu[2], double *incons)
{
	double M[2][2] = { { 0 } }, b[2] = { 0 }, sw = 0;
	for (size_t g = 0; g < ss->n_groups; g++) {
		if (!gp[g].n)
			continue;
		const struct ems_sweep *s = &ss->sweep[ss->order[ss->group_start[g]]];
		const struct peak *p = &gp[g].p[choice[g]];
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
		const struct peak *p = &gp[g].p[choice[g]];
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
static bool lobe_from_peaks(const struct em_sweepset *ss, const struct gpeaks *gp,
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
		const struct peak *p = &gp[g].p[choice[g]];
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
	if (!solve3(A, b, c))
		c[0] = c[2] = 1, c[1] = 0;
	x[0] = amp / sh;
	x[1] = mu[0];
	x[2] = mu[1];
	params_from_cov(c[0], c[2], c[1], x);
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
static bool moments_lobe(const struct em_sweepset *ss, const double *yv, const double *wt,
			 double *x)
{
	struct gpeaks gp[MAX_GROUPS];
	int choice[MAX_GROUPS] = { 0 };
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
		gp[g].p[0].V = fmax(V, sig2 + EMS_BOX_VAR + VAR_FLOOR);
		gp[g].p[0].h = mx;
	}
	double inc;
	return lobe_from_peaks(ss, gp, choice, x, &inc);
}

/* One lobe from the mean and variance of each group's whole response. */
static bool moments_init(const struct em_sweepset *ss, const struct em_work *w, double *x)
{
	return moments_lobe(ss, w->ysum, w->w, x);
}

/* Best-agreeing peak choice (lobe A) and its complement (lobe B, if different). */
static int init_lobes(const struct em_sweepset *ss, const struct gpeaks *gp, double *xa,
		      double *xb)
{
	int choice[MAX_GROUPS] = { 0 }, best[MAX_GROUPS] = { 0 }, two[MAX_GROUPS], n2 = 0;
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

static bool near_edge(const double *x, int nl, double W, double H)
{
	for (int l = 0; l < nl; l++) {
		const double *p = x + EMS_LOBE_PARAMS * l;
		double suu, svv, suv;
		sigma_of(p, &suu, &svv, &suv);
		double su = 5 * sqrt(suu + EMS_BOX_VAR), sv = 5 * sqrt(svv + EMS_BOX_VAR);
		if (p[1] - su < 0 || p[1] + su > W || p[2] - sv < 0 || p[2] + sv > H)
			return true;
	}
	return false;
}

/* A plausible lobe during the search: finite, within the bounds of em_lobe_valid. */
static bool lobe_ok(const double *x, double W, double H)
{
	for (int i = 0; i < EMS_LOBE_PARAMS; i++)
		if (!isfinite(x[i]))
			return false;
	struct em_lobe l;
	em_lobe_from_params(x, &l);
	l.a[0] = l.a[1] = l.a[2] = fmin(x[0], EM_AMP_MAX) / 3;
	return x[0] > 0 && em_lobe_valid(&l, W, H);
}

/* The sweeps that the lobes x (or the data) reach, dilated by two along each group. */
static void active_problem(const struct em_sweepset *ss, struct em_work *w, const double *x,
			   int nl, double noise, struct ems_problem *p)
{
	size_t n = ss->n, na = 0;
	double cov[EMS_MAX_LOBES][3];
	for (int l = 0; l < nl; l++)
		sigma_of(x + EMS_LOBE_PARAMS * l, &cov[l][0], &cov[l][1], &cov[l][2]);
	memset(w->mark, 0, n);
	for (size_t k = 0; k < n; k++) {
		const struct ems_sweep *s = &ss->sweep[k];
		if (w->w[k] > 0 && fabs(w->ysum[k]) > 3 * noise) {
			w->mark[k] = 1;
			continue;
		}
		for (int l = 0; l < nl; l++) {
			const double *q = x + EMS_LOBE_PARAMS * l;
			double v = s->du * s->du * cov[l][0] + 2 * s->du * s->dv * cov[l][2] +
				   s->dv * s->dv * cov[l][1];
			double T2 = s->sigma2 + 4 * v + 4 + EMS_BOX_VAR;
			double r = q[1] * s->du + q[2] * s->dv - s->offset_px;
			if (r * r < ACTIVE_K2 * T2) {
				w->mark[k] = 1;
				break;
			}
		}
	}
	for (size_t g = 0; g < ss->n_groups; g++) {
		size_t a = ss->group_start[g], b = ss->group_start[g + 1];
		for (int pass = 0; pass < 2; pass++)
			for (size_t i = a; i < b; i++) {
				size_t k = ss->order[i];
				if (w->mark[k] != 1 + pass)
					continue;
				if (i > a && !w->mark[ss->order[i - 1]])
					w->mark[ss->order[i - 1]] = 2 + pass;
				if (i + 1 < b && !w->mark[ss->order[i + 1]]) {
					w->mark[ss->order[i + 1]] = 2 + pass;
					i++;
				}
			}
	}
	for (size_t k = 0; k < n; k++)
		if (w->mark[k]) {
			w->sact[na] = ss->sweep[k];
			w->yact[na] = w->ysum[k];
			w->wact[na] = w->w[k];
			na++;
		}
	p->n = na;
	p->sweep = w->sact;
	p->y = w->yact;
	p->w = w->wact;
	p->mon_w = ss->mon_w;
	p->mon_h = ss->mon_h;
	p->edge = false;
	p->rss_tol = 0;
}

/* Refine nl lobes x; returns the RSS over every sweep (INFINITY on failure). */
static double refine(const struct em_sweepset *ss, const struct em_opts *o, struct em_work *w,
		     double *x, int nl, double noise)
{
	struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w, ss->mon_h, false, 0 };
	struct ems_problem act;
	double rss;
	for (int round = 0; round < 2; round++) {
		bool edge = near_edge(x, nl, ss->mon_w, ss->mon_h);
		if (o->active_set)
			active_problem(ss, w, x, nl, noise, &act);
		else
			act = full;
		act.edge = edge;
		if (act.n < (size_t)(EMS_LOBE_PARAMS * nl + 2))
			act = full, act.edge = edge;
		act.rss_tol = o->rss_tol * noise * noise;
		if (ems_refine(w->solver, &act, nl, x, o->max_iter, &rss))
			return INFINITY;
		if (near_edge(x, nl, ss->mon_w, ss->mon_h) == edge)
			break;
	}
	full.edge = near_edge(x, nl, ss->mon_w, ss->mon_h);
	return ems_rss(w->solver, &full, nl, x);
}

static double rms_rgb(const struct em_sweepset *ss, const struct em_work *w, const float *y)
{
	double s = 0;
	size_t c = 0;
	for (size_t k = 0; k < ss->n; k++)
		if (w->w[k] > 0)
			for (int ch = 0; ch < 3; ch++)
				s += (double)y[3 * k + ch] * y[3 * k + ch], c++;
	return c ? sqrt(s / c) : 0;
}

/* RGB amplitudes for fixed geometry (non-negative least squares), and the residual. */
static double amplitudes(const struct em_sweepset *ss, struct em_work *w, const double *x,
			 int nl, const float *y, double a[2][3])
{
	struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w, ss->mon_h, false, 0 };
	full.edge = near_edge(x, nl, ss->mon_w, ss->mon_h);
	for (int l = 0; l < nl; l++) {
		double xl[EMS_LOBE_PARAMS];
		memcpy(xl, x + EMS_LOBE_PARAMS * l, sizeof(xl));
		xl[0] = 1;
		ems_predict(&full, 1, xl, w->basis + (size_t)l * ss->n, NULL);
	}
	const double *R0 = w->basis, *R1 = w->basis + ss->n;
	double s2 = 0;
	size_t cnt = 0;
	for (int ch = 0; ch < 3; ch++) {
		double m00 = 0, m01 = 0, m11 = 0, b0 = 0, b1 = 0, yy = 0;
		for (size_t k = 0; k < ss->n; k++) {
			if (!(w->w[k] > 0))
				continue;
			double yk = y[3 * k + ch];
			m00 += R0[k] * R0[k];
			b0 += R0[k] * yk;
			yy += yk * yk;
			if (nl == 2) {
				m01 += R0[k] * R1[k];
				m11 += R1[k] * R1[k];
				b1 += R1[k] * yk;
			}
			cnt++;
		}
		double a0 = 0, a1 = 0;
		if (nl == 2) {
			double det = m00 * m11 - m01 * m01;
			if (det > 1e-12 * m00 * m11) {
				a0 = (m11 * b0 - m01 * b1) / det;
				a1 = (m00 * b1 - m01 * b0) / det;
			}
			if (!(a0 >= 0 && a1 >= 0)) { /* best single non-negative */
				double s0 = m00 > 0 ? fmax(b0 / m00, 0) : 0;
				double s1 = m11 > 0 ? fmax(b1 / m11, 0) : 0;
				double r0 = yy - 2 * s0 * b0 + s0 * s0 * m00;
				double r1 = yy - 2 * s1 * b1 + s1 * s1 * m11;
				if (r0 <= r1)
					a0 = s0, a1 = 0;
				else
					a0 = 0, a1 = s1;
			}
		} else {
			a0 = m00 > 0 ? fmax(b0 / m00, 0) : 0;
		}
		if (!isfinite(a0) || !isfinite(a1))
			a0 = a1 = 0;
		a[0][ch] = a0;
		a[1][ch] = a1;
		for (size_t k = 0; k < ss->n; k++) {
			if (!(w->w[k] > 0))
				continue;
			double r = y[3 * k + ch] - a0 * R0[k] - (nl == 2 ? a1 * R1[k] : 0);
			s2 += r * r;
		}
	}
	return cnt ? sqrt(s2 / cnt) : 0;
}

/* Median of a[0..m) (reordered in place), m > 0. */
static double median_inplace(double *a, size_t m)
{
	size_t h = m / 2, lo = 0, hi = m - 1;
	while (lo < hi) {
		double piv = a[(lo + hi) / 2];
		size_t i = lo, j = hi;
		while (i <= j) {
			while (a[i] < piv)
				i++;
			while (a[j] > piv)
				j--;
			if (i <= j) {
				double t = a[i];
				a[i] = a[j];
				a[j] = t;
				i++;
				if (j == 0)
					break;
				j--;
			}
		}
		if (h <= j)
			hi = j;
		else if (h >= i)
			lo = i;
		else
			break;
	}
	return a[h];
}

/*
 * Noise variance from the sweeps the lobe x does not reach (robust: 1.4826 *
 * median |y|, squared); 0 if there are too few of them.
 */
static double far_noise2(const struct em_sweepset *ss, struct em_work *w, const double *x,
			 double peak)
{
	struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w, ss->mon_h, false, 0 };
	ems_predict(&full, 1, x, w->pred, NULL);
	size_t m = 0;
	for (size_t k = 0; k < ss->n; k++)
		if (w->w[k] > 0 && fabs(w->pred[k]) < 1e-4 * peak)
			w->tmp[m++] = fabs(w->ysum[k]);
	if (m < 16)
		return 0;
	double med = median_inplace(w->tmp, m);
	double s = 1.4826 * med;
	return s * s;
}

static bool project_lobe(double *x, double W, double H);

int em_fit_pixel(const struct em_sweepset *ss, const struct em_opts *o, struct em_work *w,
		 const float *y, struct em_fit *out)
{
	size_t n = ss->n, valid = 0;
	double peak = 0, yy = 0;
	struct gpeaks gp[MAX_GROUPS];
	double x1[EMS_LOBE_PARAMS], xb[EMS_LOBE_PARAMS], x2[2 * EMS_LOBE_PARAMS];
	double x0[EMS_LOBE_PARAMS]; /* the closed-form peak lobe, before refinement */

	memset(out, 0, sizeof(*out));
	if (!w || w->n < n)
		return -VT_ERANGE;
	for (size_t k = 0; k < n; k++) {
		float r = y[3 * k], g = y[3 * k + 1], b = y[3 * k + 2];
		if (isfinite(r) && isfinite(g) && isfinite(b) && fabsf(r) < 1e30f &&
		    fabsf(g) < 1e30f && fabsf(b) < 1e30f) {
			w->w[k] = 1;
			w->ysum[k] = (double)r + g + b;
			peak = fmax(peak, w->ysum[k]);
			yy += w->ysum[k] * w->ysum[k];
			valid++;
		} else {
			w->w[k] = 0;
			w->ysum[k] = 0;
		}
	}
	if (valid < MIN_VALID) {
		out->residual = EM_RESIDUAL_SATURATED;
		return 0;
	}
	out->residual = rms_rgb(ss, w, y);
	if (!(peak > o->dark))
		return 0;
	/* noise: the floor, or the robust spread of all samples (most sweeps miss the lobe) */
	size_t m = 0;
	for (size_t g = 0; g < ss->n_groups; g++)
		for (size_t i = ss->group_start[g] + 1; i < ss->group_start[g + 1]; i++) {
			size_t a = ss->order[i - 1], b = ss->order[i];
			if (w->w[a] > 0 && w->w[b] > 0)
				w->tmp[m++] = fabs(w->ysum[b] - w->ysum[a]);
		}
	double noise = o->noise_abs + o->noise_rel * peak;
	if (m >= 16) /* differences of neighbours: the smooth response cancels */
		noise = fmax(noise, 1.4826 * M_SQRT1_2 * median_inplace(w->tmp, m));
	for (size_t g = 0; g < ss->n_groups; g++)
		group_peaks(ss, g, w->ysum, w->w, noise, w->tmp, w->tmp + n, &gp[g]);
	int ninit = init_lobes(ss, gp, x1, xb);
	bool have_x0 = ninit > 0;
	if (have_x0)
		memcpy(x0, x1, sizeof(x0));
	double rss1 = INFINITY;
	if (ninit)
		rss1 = o->max_iter > 0 ? refine(ss, o, w, x1, 1, noise) : 0;
	bool bad1 = !ninit || !isfinite(rss1) || !lobe_ok(x1, ss->mon_w, ss->mon_h);
	if (bad1 || (o->max_iter > 0 && rss1 > MESSY_REL * yy)) {
		/* no peak lobe, a lobe beyond the bounds, or a response that one peak
		 * lobe explains badly (many narrow peaks: a rough surface seen
		 * through a few rays of the light spread over a wide area): one broad
		 * lobe from each group's whole-response moments, refined (or as it
		 * is if refining leaves the bounds); the better of the two */
		double xm[EMS_LOBE_PARAMS], xr[EMS_LOBE_PARAMS];
		if (moments_init(ss, w, xm)) {
			memcpy(xr, xm, sizeof(xm));
			double rm = o->max_iter > 0 ? refine(ss, o, w, xr, 1, noise) : 0;
			if (!isfinite(rm) || !lobe_ok(xr, ss->mon_w, ss->mon_h)) {
				struct ems_problem full = { ss->n, ss->sweep, w->ysum, w->w, ss->mon_w,
							    ss->mon_h, false, 0 };
				full.edge = near_edge(xm, 1, ss->mon_w, ss->mon_h);
				memcpy(xr, xm, sizeof(xm));
				rm = o->max_iter > 0 ? ems_rss(w->solver, &full, 1, xr) : 0;
			}
			if (lobe_ok(xr, ss->mon_w, ss->mon_h) && isfinite(rm) && (bad1 || rm < rss1)) {
				memcpy(x1, xr, sizeof(xr));
				rss1 = rm;
				ninit = 0;
				bad1 = false;
			}
		}
		if (bad1)
			return 0;
	}
	int nl = 1;
	double p1 = EMS_LOBE_PARAMS, p2 = 2 * EMS_LOBE_PARAMS, ln_n = log((double)valid);
	double floor2 = noise * noise;
	/* floor: half-float rounding of each sample, plus the absolute floor */
	floor2 = o->noise_abs * o->noise_abs + o->noise_rel * o->noise_rel * yy / (double)valid;
	if (near_edge(x1, 1, ss->mon_w, ss->mon_h)) /* the edge model's own error (~1e-3) */
		floor2 += EDGE_MODEL_REL * EDGE_MODEL_REL * yy / (double)valid;
	double s2_far = fmax(far_noise2(ss, w, x1, peak), floor2);
#ifdef EM_TRACE
	fprintf(stderr, "gate: rss1 %g yy %g s2far %g floor2 %g valid %zu\n", rss1, yy, s2_far,
		floor2, valid);
#endif
	if (o->max_lobes >= 2 && rss1 > o->try2_rel * yy &&
	    rss1 > ((double)valid - p1 + (p2 - p1) * ln_n) * s2_far && valid > (size_t)p2 + 2) {
		w->n_try2++;
		double best = INFINITY, cand[2 * EMS_LOBE_PARAMS];
		static const int order[5] = { 1, 3, 4, 0, 2 };
		/* a response one lobe explains badly (thin glass, rough surfaces at
		 * low resolution: a sharp lobe beside a broad remainder) gets the
		 * starts with a broad remainder and more steps (12 parameters from
		 * rough starts); the others the three classic starts as they were */
		bool hard = rss1 >= BROAD_REL * yy;
		struct em_opts o2 = *o;
		if (hard)
			o2.max_iter = 3 * o->max_iter;
		for (int si = 0; si < 5; si++) {
			int start = order[si];
			if (start >= 3 && !hard)
				continue;
			memcpy(cand, x1, sizeof(x1));
			if (start == 0) {
				if (ninit < 2)
					continue;
				memcpy(cand + EMS_LOBE_PARAMS, xb, sizeof(xb));
			} else if (start == 1) { /* the residual's peaks */
				struct ems_problem full = { n, ss->sweep, w->ysum, w->w, ss->mon_w,
							    ss->mon_h, false, 0 };
				full.edge = near_edge(x1, 1, ss->mon_w, ss->mon_h);
				ems_predict(&full, 1, x1, w->pred, NULL);
				for (size_t k = 0; k < n; k++)
					w->pred[k] = w->ysum[k] - w->pred[k];
				struct gpeaks rp[MAX_GROUPS];
				for (size_t g = 0; g < ss->n_groups; g++) {
					group_peaks(ss, g, w->pred, w->w, noise, w->tmp, w->tmp + n,
						    &rp[g]);
					rp[g].n = rp[g].n ? 1 : 0;
				}
				double dummy[EMS_LOBE_PARAMS];
				if (!init_lobes(ss, rp, cand + EMS_LOBE_PARAMS, dummy))
					continue;
			} else if (start == 3 || start == 4) {
				/* a sharp lobe (the refined one, or the peak lobe before
				 * refinement smeared it) and the moments of what it leaves:
				 * a broad remainder beside it (thin glass at low resolution) */
				if (start == 4) {
					if (!have_x0)
						continue;
					memcpy(cand, x0, sizeof(x0));
				}
				struct ems_problem full = { n, ss->sweep, w->ysum, w->w, ss->mon_w,
							    ss->mon_h, false, 0 };
				full.edge = near_edge(cand, 1, ss->mon_w, ss->mon_h);
				ems_predict(&full, 1, cand, w->pred, NULL);
				for (size_t k = 0; k < n; k++)
					w->pred[k] = w->ysum[k] - w->pred[k];
				if (!moments_lobe(ss, w->pred, w->w, cand + EMS_LOBE_PARAMS))
					continue;
			} else { /* split along the major axis */
				struct em_lobe l;
				em_lobe_from_params(x1, &l);
				double a2 = l.sigma_major * l.sigma_major,
				       b2 = l.sigma_minor * l.sigma_minor;
				double d = sqrt(fmax(a2 - b2, 0.25 * a2));
				double c = cos(l.theta), s = sin(l.theta);
				struct em_lobe la = l, lb = l;
				la.sigma_major = lb.sigma_major = l.sigma_minor;
				if (a2 - b2 < 0.25 * a2)
					la.sigma_minor = lb.sigma_minor = la.sigma_major =
						lb.sigma_major = sqrt(0.75 * b2);
				la.u += d * c, la.v += d * s;
				lb.u -= d * c, lb.v -= d * s;
				em_params_from_lobe(&la, 0.5 * x1[0], cand);
				em_params_from_lobe(&lb, 0.5 * x1[0], cand + EMS_LOBE_PARAMS);
			}
			double rss2 = refine(ss, &o2, w, cand, 2, noise);
			if (rss2 < best && lobe_ok(cand, ss->mon_w, ss->mon_h) &&
			    lobe_ok(cand + EMS_LOBE_PARAMS, ss->mon_w, ss->mon_h)) {
				best = rss2;
				memcpy(x2, cand, sizeof(x2));
			}
			/* a start that clearly earns its keep ends the search */
			double s2e = fmax(best / (double)(valid - (size_t)p2), s2_far);
			if (isfinite(best) && (rss1 - best) / s2e > 4 * (p2 - p1) * ln_n)
				break;
		}
#ifdef EM_TRACE
		fprintf(stderr, "rss1 %g yy %g best2 %g s2far %g floor2 %g valid %zu\n", rss1, yy, best,
			s2_far, floor2, valid);
#endif
		if (isfinite(best)) {
			double s2 = fmax(best / (double)(valid - (size_t)p2), s2_far);
			double A1 = x2[0], A2 = x2[EMS_LOBE_PARAMS];
			bool earns = (rss1 - best) / s2 > (p2 - p1) * ln_n;
			bool both = A1 >= o->min_amp_frac * (A1 + A2) &&
				    A2 >= o->min_amp_frac * (A1 + A2);
			if (earns && both)
				nl = 2;
		}
	}
	double *x = nl == 2 ? x2 : x1;
	if (nl == 2 && x2[EMS_LOBE_PARAMS] > x2[0]) { /* stronger first */
		double t[EMS_LOBE_PARAMS];
		memcpy(t, x2, sizeof(t));
		memcpy(x2, x2 + EMS_LOBE_PARAMS, sizeof(t));
		memcpy(x2 + EMS_LOBE_PARAMS, t, sizeof(t));
	}
	/* RGB amplitudes; a lobe outside the bounds (em_lobe_valid) sends a two-lobe
	 * fit back to the one-lobe one, that to one lobe from the moments of the
	 * whole responses (the part of the light that reaches the monitor: a lobe
	 * cut by the edge stays on it), refined if that stays in bounds, and that
	 * to no lobe */
	double xm[EMS_LOBE_PARAMS], xp[EMS_LOBE_PARAMS];
	bool moments_tried = false, projected = false, clamp_amp = false;
	memcpy(xp, x1, sizeof(xp));
	for (;;) {
		double a[2][3];
		double res = amplitudes(ss, w, x, nl, y, a);
		if (clamp_amp)
			for (int c = 0; c < 3; c++)
				a[0][c] = fmin(a[0][c], EM_AMP_MAX);
		int kept = 0;
		bool bad = false;
		for (int l = 0; l < nl; l++) {
			if (!(a[l][0] + a[l][1] + a[l][2] > 0))
				continue; /* NNLS gave it nothing: the other lobe alone */
			struct em_lobe *lo = &out->lobe[kept];
			em_lobe_from_params(x + EMS_LOBE_PARAMS * l, lo);
			memcpy(lo->a, a[l], sizeof(lo->a));
			if (!em_lobe_valid(lo, ss->mon_w, ss->mon_h))
				bad = true;
			kept++;
		}
		if (bad || !isfinite(res)) {
			memset(out->lobe, 0, sizeof(out->lobe));
			if (nl == 2) {
				nl = 1;
				x = x1;
				continue;
			}
			if (!moments_tried) {
				moments_tried = true;
				memcpy(xp, x1, sizeof(xp));
				if (moments_init(ss, w, xm)) {
					memcpy(x1, xm, sizeof(xm));
					double r1 = o->max_iter > 0 ? refine(ss, o, w, x1, 1, noise) : 0;
					x = isfinite(r1) && lobe_ok(x1, ss->mon_w, ss->mon_h) ? x1 : xm;
					continue;
				}
			}
			if (!projected && project_lobe(xp, ss->mon_w, ss->mon_h)) {
				/* last: the one-lobe geometry clamped into the bounds, its
				 * amplitudes clamped to EM_AMP_MAX (a lobe beyond the edge
				 * trades amplitude for distance; compositing sees the rest) */
				projected = true;
				x = xp;
				clamp_amp = true;
				continue;
			}
			kept = 0;
		}
		out->count = kept;
		if (kept)
			out->residual = res;
		return 0;
	}
}

/* Clamp lobe parameters x into em_lobe_valid's geometric bounds; false if not finite. */
static bool project_lobe(double *x, double W, double H)
{
	for (int i = 1; i < EMS_LOBE_PARAMS; i++)
		if (!isfinite(x[i]))
			return false;
	struct em_lobe l;
	em_lobe_from_params(x, &l);
	double mu = EM_CENTRE_MARGIN * W, mv = EM_CENTRE_MARGIN * H;
	double smax = EM_SIGMA_MAX_FRAC * fmax(W, H) * (1 - 1e-9);
	l.u = fmin(fmax(l.u, -mu), W + mu);
	l.v = fmin(fmax(l.v, -mv), H + mv);
	l.sigma_major = fmin(fmax(l.sigma_major, EM_SIGMA_MIN * 1.001), smax);
	l.sigma_minor = fmin(fmax(l.sigma_minor, EM_SIGMA_MIN * 1.001), l.sigma_major);
	em_params_from_lobe(&l, 1, x);
	return true;
}

bool em_lobe_valid(const struct em_lobe *l, double mon_w, double mon_h)
{
	double v[8] = { l->a[0], l->a[1], l->a[2], l->u, l->v, l->sigma_major, l->sigma_minor,
			l->theta };
	for (int i = 0; i < 8; i++)
		if (!isfinite(v[i]))
			return false;
	for (int c = 0; c < 3; c++)
		if (!(l->a[c] >= 0 && l->a[c] <= EM_AMP_MAX))
			return false;
	double mu = EM_CENTRE_MARGIN * mon_w, mv = EM_CENTRE_MARGIN * mon_h;
	return l->a[0] + l->a[1] + l->a[2] > 0 && l->u >= -mu && l->u <= mon_w + mu &&
	       l->v >= -mv && l->v <= mon_h + mv && l->sigma_minor >= EM_SIGMA_MIN * (1 - 1e-9) &&
	       l->sigma_major >= l->sigma_minor &&
	       l->sigma_major <= EM_SIGMA_MAX_FRAC * fmax(mon_w, mon_h) &&
	       l->theta >= -M_PI / 2 - 1e-6 && l->theta <= M_PI / 2 + 1e-6; /* float storage */
}

void em_pack(const struct em_fit *f, float *px)
{
	memset(px, 0, EM_CHANNELS * sizeof(float));
	for (int l = 0; l < f->count && l < EMS_MAX_LOBES; l++) {
		const struct em_lobe *lo = &f->lobe[l];
		float *q = px + 8 * l;
		q[0] = (float)lo->a[0];
		q[1] = (float)lo->a[1];
		q[2] = (float)lo->a[2];
		q[3] = (float)lo->u;
		q[4] = (float)lo->v;
		q[5] = (float)lo->sigma_major;
		q[6] = (float)lo->sigma_minor;
		q[7] = (float)lo->theta;
	}
	for (int i = 0; i < 16; i++)
		if (!isfinite(px[i]) || fabsf(px[i]) > 1e30f) { /* never write a non-finite matte */
			memset(px, 0, 16 * sizeof(float));
			px[16] = isfinite(f->residual) ? (float)f->residual : EM_RESIDUAL_SATURATED;
			px[17] = 0;
			px[18] = px[19] = -1;
			return;
		}
	px[16] = isfinite(f->residual) ? (float)f->residual : (float)EM_RESIDUAL_SATURATED;
	px[17] = (float)f->count;
	px[18] = -1;
	px[19] = -1;
}

void em_unpack(const float *px, struct em_fit *f)
{
	memset(f, 0, sizeof(*f));
	f->count = (int)px[17];
	if (f->count < 0 || f->count > EMS_MAX_LOBES || !isfinite(px[17]))
		f->count = 0;
	f->residual = px[16];
	for (int l = 0; l < f->count; l++) {
		const float *q = px + 8 * l;
		struct em_lobe *lo = &f->lobe[l];
		lo->a[0] = q[0];
		lo->a[1] = q[1];
		lo->a[2] = q[2];
		lo->u = q[3];
		lo->v = q[4];
		lo->sigma_major = q[5];
		lo->sigma_minor = q[6];
		lo->theta = q[7];
	}
}

/* ---- the stage over a capture set ----------------------------------------- */

#define CHUNK_W 256

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

struct run_ctx {
	const struct capture_set *cs;
	const struct em_sweepset *ss;
	const struct em_opts *o;
	struct em_opts obg;             /* background pixels: one lobe */
	const size_t *img_idx;          /* sweep k -> capture-set image */
	size_t W, H;
	size_t cx, cy, cw, ch;          /* the chunk */
	size_t n_slots;
	size_t *slot_px;                /* slot -> chunk pixel (y * cw + x) */
	size_t *px_slot;                /* chunk pixel -> slot or SIZE_MAX */
	signed char *role;              /* chunk pixel: -1 skip, 0 background, 1 object */
	float *buf;                     /* n_slots x n x 3 */
	const struct vt_image *alpha;
	const float *black;             /* W x H x 3 or NULL */
	struct vt_image *res;
	struct em_work *work[64];
	int fit_role;
	bool has_flags;                 /* sweeps carry the HDR merge's "flags" channel */
	pthread_mutex_t lock;
	int rc;
	struct vt_err err;
};

static void set_fail(struct run_ctx *c, int rc, const struct vt_err *e)
{
	pthread_mutex_lock(&c->lock);
	if (!c->rc) {
		c->rc = rc;
		if (e)
			c->err = *e;
	}
	pthread_mutex_unlock(&c->lock);
}

/* Read the chunk of sweep image k and scatter it into the slots. */
static void read_sweeps(void *ctx, size_t begin, size_t end, int thread)
{
	struct run_ctx *c = ctx;
	static const char *const rgb[4] = { "R", "G", "B", "flags" };
	size_t n = c->ss->n;
	for (size_t k = begin; k < end && !c->rc; k++) {
		const struct cs_image *im = &c->cs->image[c->img_idx[k]];
		struct vt_image reg = { 0 }, whole = { 0 };
		struct vt_err e = { "" };
		char path[PATH_MAX + 200];
		int rc;
		cs_path(c->cs, im->file, path, sizeof(path));
		const float *src;
		size_t stride;
		if (im->linear_png) {
			if ((rc = cs_read_image(c->cs, im, &whole, &e))) {
				set_fail(c, rc, &e);
				return;
			}
			src = whole.data + (c->cy * c->W + c->cx) * 3;
			stride = c->W;
		} else {
			rc = exrio_read_region(path, rgb, c->has_flags ? 4 : 3, c->cx, c->cy, c->cw,
					       c->ch, &reg, NULL, &e);
			if (rc == -VT_EMISSING && c->has_flags) /* this file has no flags */
				rc = exrio_read_region(path, rgb, 3, c->cx, c->cy, c->cw, c->ch, &reg,
						       NULL, &e);
			if (rc) {
				set_fail(c, rc, &e);
				return;
			}
			if (reg.width != c->cw || reg.height != c->ch) {
				vt_errf(&e, -VT_EFORMAT, "envmatte: %s: region read returned %zux%zu", path,
					reg.width, reg.height);
				img_free(&reg);
				set_fail(c, -VT_EFORMAT, &e);
				return;
			}
			src = reg.data;
			stride = c->cw;
		}
		size_t nc = im->linear_png ? 3 : reg.channels;
		for (size_t s = 0; s < c->n_slots; s++) {
			size_t p = c->slot_px[s], x = p % c->cw, y = p / c->cw;
			const float *v = src + (y * stride + x) * nc;
			float *d = c->buf + (s * n + k) * 3;
			bool sat = nc == 4 && ((int)v[3] & HDR_SATURATED);
			d[0] = sat ? NAN : v[0]; /* flagged saturated: left out of the fit */
			d[1] = sat ? NAN : v[1];
			d[2] = sat ? NAN : v[2];
		}
		img_free(&reg);
		img_free(&whole);
	}
}

static double alpha_at(const struct run_ctx *c, size_t gp)
{
	if (!c->alpha)
		return 1;
	double a = c->alpha->data[gp * c->alpha->channels];
	return isfinite(a) ? fmin(fmax(a, 0), 1) : 1;
}

/*
 * Straight-through position of chunk pixel (x, y) from the background fits
 * within 3 px (local affine map; nearest when fewer than 3), with the mean
 * background lobe size and amplitude. false if no background neighbour.
 */
static bool local_direct(const struct run_ctx *c, size_t x, size_t y, double D[2],
			 double *sigma, double amp[3])
{
	double sx = 0, sy = 0, su = 0, sv = 0, sxx = 0, sxy = 0, syy = 0, sxu = 0, syu = 0,
	       sxv = 0, syv = 0, ss = 0, sa[3] = { 0 }, best = INFINITY;
	size_t m = 0;
	for (long dy = -3; dy <= 3; dy++)
		for (long dx = -3; dx <= 3; dx++) {
			long xx = (long)x + dx, yy = (long)y + dy;
			if (xx < 0 || yy < 0 || xx >= (long)c->cw || yy >= (long)c->ch)
				continue;
			size_t q = (size_t)yy * c->cw + (size_t)xx;
			if (c->role[q] != 0)
				continue;
			const float *r = img_px(c->res, c->cx + (size_t)xx, c->cy + (size_t)yy);
			if (r[17] < 1 || !(r[5] < 3))
				continue;
			double u = r[3], v = r[4], fx = (double)dx, fy = (double)dy;
			sx += fx, sy += fy, su += u, sv += v;
			sxx += fx * fx, sxy += fx * fy, syy += fy * fy;
			sxu += fx * u, syu += fy * u, sxv += fx * v, syv += fy * v;
			ss += r[5];
			for (int ch = 0; ch < 3; ch++)
				sa[ch] += r[ch];
			double d2 = fx * fx + fy * fy;
			if (d2 < best)
				best = d2, D[0] = u, D[1] = v;
			m++;
		}
	if (!m)
		return false;
	*sigma = ss / (double)m;
	for (int ch = 0; ch < 3; ch++)
		amp[ch] = sa[ch] / (double)m;
	if (m >= 3) { /* [m sx sy; sx sxx sxy; sy sxy syy] [a0 a1 a2] = [su sxu syu] */
		double A[3][3] = { { (double)m, sx, sy }, { sx, sxx, sxy }, { sy, sxy, syy } };
		double B[3][3];
		double bu[3] = { su, sxu, syu }, bv[3] = { sv, sxv, syv }, ku[3], kv[3];
		memcpy(B, A, sizeof(A));
		if (solve3(A, bu, ku) && solve3(B, bv, kv)) {
			D[0] = ku[0];
			D[1] = kv[0];
		}
	}
	return true;
}

static void fit_slots(void *ctx, size_t begin, size_t end, int thread)
{
	struct run_ctx *c = ctx;
	size_t n = c->ss->n;
	struct em_work *w = c->work[thread];
	float *y = malloc(n * 3 * sizeof(float));
	double *pred = malloc(n * sizeof(double));
	if (!y || !pred) {
		set_fail(c, -ENOMEM, NULL);
		goto out;
	}
	for (size_t s = begin; s < end; s++) {
		size_t p = c->slot_px[s], x = p % c->cw, yy = p / c->cw;
		if (c->role[p] != c->fit_role)
			continue;
		size_t gx = c->cx + x, gy = c->cy + yy, gp = gy * c->W + gx;
		const float *src = c->buf + s * n * 3;
		for (size_t i = 0; i < 3 * n; i++)
			y[i] = src[i] - (c->black ? c->black[gp * 3 + i % 3] : 0.0f);
		float *out = img_px(c->res, gx, gy);
		double D[2] = { -1, -1 }, sig = 0.3, amp[3];
		bool haveD = false;
		double a = alpha_at(c, gp);
		if (c->fit_role == 1 && c->alpha && c->o->split_direct)
			haveD = local_direct(c, x, yy, D, &sig, amp);
		if (haveD && a < 1) { /* remove (1 - alpha) x the straight-through response */
			struct em_lobe l = { { 1, 1, 1 }, D[0], D[1], fmax(sig, 0.05), fmax(sig, 0.05), 0 };
			double xl[EMS_LOBE_PARAMS];
			struct ems_problem pb = { n, c->ss->sweep, NULL, NULL, c->ss->mon_w,
						  c->ss->mon_h, false, 0 };
			em_params_from_lobe(&l, 1, xl);
			pb.edge = near_edge(xl, 1, c->ss->mon_w, c->ss->mon_h);
			ems_predict(&pb, 1, xl, pred, NULL);
			for (size_t k = 0; k < n; k++)
				for (int ch = 0; ch < 3; ch++)
					y[3 * k + ch] -= (float)((1 - a) * amp[ch] * pred[k]);
		}
		struct em_fit f;
		int rc = em_fit_pixel(c->ss, c->fit_role ? c->o : &c->obg, w, y, &f);
		if (rc) {
			set_fail(c, rc, NULL);
			break;
		}
		if (c->fit_role == 0) { /* background: only where it looks through */
			em_pack(&f, out);
			if (f.count) {
				out[18] = (float)f.lobe[0].u;
				out[19] = (float)f.lobe[0].v;
			}
			/* keep the lobe in the channels for the neighbours, flagged by count */
		} else {
			em_pack(&f, out);
			if (haveD) {
				out[18] = (float)D[0];
				out[19] = (float)D[1];
			} else if (!f.count) {
				out[18] = out[19] = -2; /* no response: not looking at this monitor */
			}
		}
		if (c->black)
			for (int ch = 0; ch < 3; ch++)
				out[20 + ch] = c->black[gp * 3 + ch];
	}
out:
	free(y);
	free(pred);
}

/* Cubic polynomial map (x, y) -> D fitted to the background pixels; fills unknown D. */
static void global_direct(struct vt_image *res, const struct vt_image *alpha,
			  const unsigned char *is_bg)
{
	size_t W = res->width, H = res->height;
	enum { NT = 10 };
	double sx = 2.0 / (double)W, sy = 2.0 / (double)H;
	double coef[2][NT] = { { 0 } };
	for (int pass = 0; pass < 2; pass++) {
		static double M[NT][NT + 2];
		memset(M, 0, sizeof(M));
		size_t m = 0;
		for (size_t p = 0; p < W * H; p++) {
			const float *r = res->data + p * EM_CHANNELS;
			if (!is_bg[p] || r[17] < 1 || !(r[18] >= 0))
				continue;
			double x = (double)(p % W) * sx - 1, y = (double)(p / W) * sy - 1;
			double t[NT] = { 1, x, y, x * x, x * y, y * y, x * x * x, x * x * y, x * y * y,
					 y * y * y };
			if (pass) {
				double eu = r[18], ev = r[19];
				for (int i = 0; i < NT; i++)
					eu -= coef[0][i] * t[i], ev -= coef[1][i] * t[i];
				if (eu * eu + ev * ev > 9)
					continue; /* outlier (another monitor, a reflection) */
			}
			for (int i = 0; i < NT; i++) {
				for (int j = 0; j < NT; j++)
					M[i][j] += t[i] * t[j];
				M[i][NT] += t[i] * r[18];
				M[i][NT + 1] += t[i] * r[19];
			}
			m++;
		}
		if (m < 3 * NT)
			return;
		for (int i = 0; i < NT; i++)
			M[i][i] += 1e-9 * (M[0][0] + 1);
		/* Gauss–Jordan on the normal equations, two right-hand sides */
		for (int col = 0; col < NT; col++) {
			int piv = col;
			for (int r = col + 1; r < NT; r++)
				if (fabs(M[r][col]) > fabs(M[piv][col]))
					piv = r;
			if (!(fabs(M[piv][col]) > 1e-300))
				return;
			for (int k = 0; k < NT + 2; k++) {
				double t = M[col][k];
				M[col][k] = M[piv][k];
				M[piv][k] = t;
			}
			for (int r = 0; r < NT; r++) {
				if (r == col)
					continue;
				double f = M[r][col] / M[col][col];
				for (int k = col; k < NT + 2; k++)
					M[r][k] -= f * M[col][k];
			}
		}
		for (int i = 0; i < NT; i++) {
			coef[0][i] = M[i][NT] / M[i][i];
			coef[1][i] = M[i][NT + 1] / M[i][i];
		}
	}
	for (size_t p = 0; p < W * H; p++) {
		float *r = res->data + p * EM_CHANNELS;
		if (is_bg[p] || r[18] != -1)
			continue; /* known, or -2: the pixel sees no sweep */
		if (alpha && alpha->data[p * alpha->channels] >= 1.0f)
			continue;
		double x = (double)(p % W) * sx - 1, y = (double)(p / W) * sy - 1;
		double t[NT] = { 1, x, y, x * x, x * y, y * y, x * x * x, x * x * y, x * y * y,
				 y * y * y };
		double u = 0, v = 0;
		for (int i = 0; i < NT; i++)
			u += coef[0][i] * t[i], v += coef[1][i] * t[i];
		if (isfinite(u) && isfinite(v) && u >= 0 && v >= 0) {
			r[18] = (float)u;
			r[19] = (float)v;
		}
	}
}

/* Whether sweep image im was shown on `monitor` ("all" counts as the back monitor, as before). */
static bool on_monitor(const struct cs_image *im, int monitor)
{
	return monitor == RIG_BOTTOM ? im->monitor == RIG_BOTTOM : im->monitor != RIG_BOTTOM;
}

size_t em_count_sweeps(const struct capture_set *cs, int monitor)
{
	size_t n = 0;

	for (size_t i = 0; i < cs->n_images; i++)
		n += cs->image[i].kind == CS_SWEEP && on_monitor(&cs->image[i], monitor);
	return n;
}

int em_run(const struct capture_set *cs, const struct vt_image *alpha, const struct em_opts *o,
	   struct vt_image *result, struct vt_image *block_used, struct em_stats *stats,
	   struct vt_err *err)
{
	return em_run_monitor(cs, RIG_BACK, alpha, o, result, block_used, stats, err);
}

int em_run_monitor(const struct capture_set *cs, int monitor, const struct vt_image *alpha,
		   const struct em_opts *o, struct vt_image *result, struct vt_image *block_used,
		   struct em_stats *stats, struct vt_err *err)
{
	struct em_opts def;
	struct em_sweepset all = { 0 }, ss = { 0 };
	struct ems_sweep *sw = NULL;
	size_t *idx = NULL, *img_idx = NULL, *keep = NULL, nsel;
	struct vt_image black = { 0 };
	struct run_ctx c;
	unsigned char *is_bg = NULL;
	struct em_stats st = { 0 };
	int rc = 0, nt;

	memset(result, 0, sizeof(*result));
	memset(block_used, 0, sizeof(*block_used));
	memset(&c, 0, sizeof(c));
	pthread_mutex_init(&c.lock, NULL);
	if (!o) {
		em_opts_default(&def);
		o = &def;
	}
	size_t W = cs->width, H = cs->height;
	if (monitor != RIG_BACK && monitor != RIG_BOTTOM)
		return vt_errf(err, -VT_ERANGE, "envmatte: monitor %d is not back (0) or bottom (1)",
			       monitor);
	if (monitor == RIG_BOTTOM && (cs->n_monitors <= RIG_BOTTOM ||
				      !cs->monitor[RIG_BOTTOM].width_px ||
				      !cs->monitor[RIG_BOTTOM].height_px))
		return vt_errf(err, -VT_EFORMAT,
			       "envmatte: %s/captures.json has bottom-monitor sweeps but no bottom "
			       "monitor size", cs->dir);
	if (alpha && (alpha->width != W || alpha->height != H))
		return vt_errf(err, -VT_EFORMAT, "envmatte: alpha is %zux%zu, the capture set %zux%zu",
			       alpha->width, alpha->height, W, H);
	nsel = cs_select(cs, CS_SWEEP, &idx);
	sw = calloc(nsel + 1, sizeof(*sw));
	img_idx = calloc(nsel + 1, sizeof(size_t));
	keep = calloc(nsel + 1, sizeof(size_t));
	if (!idx || !sw || !img_idx || !keep) {
		rc = -ENOMEM;
		goto out;
	}
	size_t n = 0;
	for (size_t i = 0; i < nsel; i++) {
		const struct cs_image *im = &cs->image[idx[i]];
		if (!on_monitor(im, monitor))
			continue;
		sw[n].du = im->pat.dir[0];
		sw[n].dv = im->pat.dir[1];
		sw[n].offset_px = im->pat.offset_px;
		sw[n].sigma2 = im->pat.sigma_px * im->pat.sigma_px;
		sw[n].gain = (im->pat.c1[0] + im->pat.c1[1] + im->pat.c1[2]) / 3;
		img_idx[n++] = idx[i];
	}
	double mw = (double)cs->monitor[monitor].width_px, mh = (double)cs->monitor[monitor].height_px;
	if (!n) {
		rc = vt_errf(err, -VT_EMISSING, "envmatte: %s/captures.json has no sweep on the %s monitor",
			     cs->dir, monitor == RIG_BACK ? "back" : "bottom");
		goto out;
	}
	if ((rc = em_sweepset_init(&all, sw, n, mw, mh, err)))
		goto out;
	/* speed/error settings: every sweep_step-th sweep of the chosen direction groups */
	size_t nk = 0, step = o->sweep_step ? o->sweep_step : 1;
	for (size_t g = 0; g < all.n_groups; g++) {
		if (o->dir_mask && !(o->dir_mask & (1u << g)))
			continue;
		for (size_t i = all.group_start[g]; i < all.group_start[g + 1]; i++)
			if ((i - all.group_start[g]) % step == 0)
				keep[nk++] = all.order[i];
	}
	for (size_t i = 0; i < nk; i++) {
		sw[i] = all.sweep[keep[i]];
		keep[i] = img_idx[keep[i]];
	}
	memcpy(img_idx, keep, nk * sizeof(size_t));
	if ((rc = em_sweepset_init(&ss, sw, nk, mw, mh, err)))
		goto out;
	st.n_sweeps = nk;
	/* the black frame: black level and F */
	size_t *bidx = NULL, nb = cs_select(cs, CS_BLACK, &bidx);
	if (nb) {
		rc = cs_read_image(cs, &cs->image[bidx[0]], &black, err);
		free(bidx);
		if (rc)
			goto out;
	} else {
		free(bidx);
	}
	if ((rc = img_alloc(result, W, H, EM_CHANNELS, err)) ||
	    (rc = img_alloc(block_used, (W + 7) / 8, (H + 7) / 8, 1, err)))
		goto out;
	{
		struct em_fit f = { 0 };
		float empty[EM_CHANNELS];
		em_pack(&f, empty);
		for (size_t p = 0; p < W * H; p++)
			memcpy(result->data + p * EM_CHANNELS, empty, sizeof(empty));
	}
	/* roles: object (S > 0.5) and background pixels of blocks with an object pixel */
	is_bg = calloc(W * H, 1);
	if (!is_bg) {
		rc = -ENOMEM;
		goto out;
	}
	for (size_t by = 0; by < block_used->height; by++)
		for (size_t bx = 0; bx < block_used->width; bx++) {
			bool obj = false;
			for (size_t y = by * 8; y < by * 8 + 8 && y < H; y++)
				for (size_t x = bx * 8; x < bx * 8 + 8 && x < W; x++) {
					size_t p = y * W + x;
					if (!alpha || (alpha->channels > 1
							       ? alpha->data[p * alpha->channels + 1] > 0.5f
							       : alpha->data[p] > 0.05f))
						obj = true;
				}
			block_used->data[by * block_used->width + bx] = obj ? 1.0f : 0.0f;
			st.n_blocks += obj;
		}
	nt = o->threads > 0 ? o->threads : par_threads();
	if (nt > 64)
		nt = 64;
	c.cs = cs;
	c.ss = &ss;
	c.o = o;
	c.obg = *o;
	c.obg.max_lobes = 1;
	c.obg.max_iter = 0; /* background: the closed form is enough for D */
	c.img_idx = img_idx;
	c.W = W;
	c.H = H;
	c.alpha = alpha;
	c.black = black.data;
	c.res = result;
	for (int t = 0; t < nt; t++)
		if (!(c.work[t] = em_work_new(&ss))) {
			rc = -ENOMEM;
			goto out;
		}
	/* every sweep image must be there and of the camera's size (region reads
	 * would not notice a bigger one) */
	for (size_t k = 0; k < nk; k++) {
		const struct cs_image *im = &cs->image[img_idx[k]];
		char path[PATH_MAX + 200];
		struct exrio_info info;
		if (im->linear_png)
			continue; /* whole-image reads check the size */
		cs_path(cs, im->file, path, sizeof(path));
		if ((rc = exrio_info(path, &info, err)))
			goto out;
		if (info.width != W || info.height != H) {
			rc = vt_errf(err, -VT_EFORMAT, "envmatte: %s is %zux%zu, the capture set %zux%zu",
				     path, info.width, info.height, W, H);
			goto out;
		}
	}
	/* chunk geometry: tile rows of the first sweep's file */
	size_t th = 64, tw = 64;
	{
		char path[PATH_MAX + 200];
		struct exrio_info info;
		cs_path(cs, cs->image[img_idx[0]].file, path, sizeof(path));
		if (!cs->image[img_idx[0]].linear_png && exrio_info(path, &info, NULL) == 0) {
			if (info.tiled && info.tile_h && info.tile_w)
				th = info.tile_h, tw = info.tile_w;
			for (size_t i = 0; i < info.n_channels; i++)
				c.has_flags |= !strcmp(info.channel[i], "flags");
		}
	}
	size_t chmax = th, cwmax = tw >= CHUNK_W ? tw : CHUNK_W / tw * tw;
	c.px_slot = malloc(cwmax * chmax * sizeof(size_t));
	c.slot_px = malloc(cwmax * chmax * sizeof(size_t));
	c.role = malloc(cwmax * chmax);
	size_t bufn;
	void *bufp = NULL;
	if (!img_mul_ok(cwmax * chmax, nk * 3, sizeof(float), &bufn) ||
	    posix_memalign(&bufp, (size_t)2 << 20, bufn) || !c.px_slot || !c.slot_px || !c.role) {
		free(bufp);
		rc = -ENOMEM;
		goto out;
	}
	c.buf = bufp;
	/* the scatter of each sweep into the slots strides by 3 n floats: huge
	 * pages spare a TLB miss per sample (advice only) */
	(void)madvise(bufp, bufn, MADV_HUGEPAGE);
	/* chunks: runs of consecutive tiles of a tile row that hold stored blocks,
	 * at most cwmax wide, so that only those tiles are decoded */
	for (size_t cy = 0; cy < H; cy += chmax)
		for (size_t cx = 0; cx < W;) {
			size_t chh = cy + chmax <= H ? chmax : H - cy, x0 = W, x1 = cx;
			for (size_t tx = cx; tx < W && tx - (x0 < W ? x0 : tx) < cwmax; tx += tw) {
				bool need = false;
				size_t bx1 = (tx + tw < W ? tx + tw : W) - 1;
				for (size_t by = cy / 8; by <= (cy + chh - 1) / 8 && !need; by++)
					for (size_t bx = tx / 8; bx <= bx1 / 8 && !need; bx++)
						need = block_used->data[by * block_used->width + bx] >= 0.5f;
				if (!need && x0 < W)
					break;
				if (need && x0 == W)
					x0 = tx;
				x1 = tx + tw < W ? tx + tw : W;
			}
			if (x0 == W) /* nothing in the rest of the row */
				break;
			cx = x1;
			c.cx = x0;
			c.cy = cy;
			c.cw = x1 - x0;
			c.ch = chh;
			c.n_slots = 0;
			for (size_t y = 0; y < c.ch; y++)
				for (size_t x = 0; x < c.cw; x++) {
					size_t gx = c.cx + x, gy = cy + y, gp = gy * W + gx, q = y * c.cw + x;
					c.role[q] = -1;
					if (block_used->data[(gy / 8) * block_used->width + gx / 8] < 0.5f)
						continue;
					bool obj = !alpha || (alpha->channels > 1
								      ? alpha->data[gp * alpha->channels + 1] > 0.5f
								      : alpha->data[gp] > 0.05f);
					c.role[q] = obj ? 1 : 0;
					is_bg[gp] = obj ? 0 : 1;
					c.slot_px[c.n_slots++] = q;
				}
			if (!c.n_slots)
				continue;
			double t0 = now_s();
			par_for(nk, 4, nt, read_sweeps, &c);
			double t1 = now_s();
			st.seconds_read += t1 - t0;
			if (c.rc)
				break;
			c.fit_role = 0;
			par_for(c.n_slots, 16, nt, fit_slots, &c);
			c.fit_role = 1;
			par_for(c.n_slots, 8, nt, fit_slots, &c);
			st.seconds_fit += now_s() - t1;
			if (c.rc)
				break;
			for (size_t s = 0; s < c.n_slots; s++) {
				size_t q = c.slot_px[s];
				const float *r = img_px(result, c.cx + q % c.cw, cy + q / c.cw);
				if (c.role[q] == 0) {
					st.n_background++;
				} else {
					st.n_object++;
					st.lobes[(int)r[17] > 2 ? 2 : (int)r[17]]++;
					st.n_saturated += r[16] == (float)EM_RESIDUAL_SATURATED;
				}
			}
		}
	if (c.rc) {
		rc = c.rc;
		if (err && c.err.msg[0])
			*err = c.err;
		else
			vt_errf(err, rc, "envmatte: %s", vt_strerror(rc));
		goto out;
	}
	/* background pixels carry no lobe in the result (their C is (1 - 0) B(D)) */
	if (alpha) {
		if (o->split_direct)
			global_direct(result, alpha, is_bg);
		for (size_t p = 0; p < W * H; p++)
			if (is_bg[p]) {
				float *r = result->data + p * EM_CHANNELS;
				float du = r[18], dv = r[19], f0 = r[20], f1 = r[21], f2 = r[22];
				struct em_fit f = { 0 };
				em_pack(&f, r);
				r[18] = du, r[19] = dv, r[20] = f0, r[21] = f1, r[22] = f2;
			}
	}
out:
	for (int t = 0; t < 64; t++) {
		if (!c.work[t])
			continue;
		size_t a, b, d;
		ems_counts(c.work[t]->solver, &a, &b, &d);
		st.n_solves += a;
		st.n_evals += b;
		st.n_jac += d;
		st.n_try2 += c.work[t]->n_try2;
		em_work_free(c.work[t]);
	}
	free(c.buf);
	free(c.px_slot);
	free(c.slot_px);
	free(c.role);
	free(is_bg);
	img_free(&black);
	em_sweepset_free(&all);
	em_sweepset_free(&ss);
	free(sw);
	free(idx);
	free(img_idx);
	free(keep);
	pthread_mutex_destroy(&c.lock);
	if (rc) {
		img_free(result);
		img_free(block_used);
	}
	if (stats)
		*stats = st;
	return rc;
}
