#include "workers/em_format.h"

#include <math.h>
#include <string.h>

const char *const em_channel_names[EM_CHANNELS] = {
	"g0.aR", "g0.aG", "g0.aB", "g0.u", "g0.v", "g0.smaj", "g0.smin", "g0.theta",
	"g1.aR", "g1.aG", "g1.aB", "g1.u", "g1.v", "g1.smaj", "g1.smin", "g1.theta",
	"residual", "count", "Du", "Dv", "FR", "FG", "FB",
};
_Static_assert(EM_CH_LOBE * EM_MAX_LOBES == EM_CH_RESIDUAL && EM_CH_COUNT == EM_CH_RESIDUAL + 1 &&
		       EM_CH_DU == EM_CH_COUNT + 1 && EM_CH_DV == EM_CH_DU + 1 && EM_CH_F == EM_CH_DV + 1 &&
		       EM_CH_F + 3 == EM_CHANNELS,
	       "em_format.h's channel offsets follow em_channel_names");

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

static double ncdf(double z)
{
	return 0.5 * erfc(-z * M_SQRT1_2);
}

double em_lobe_share_on(const struct em_lobe *l, double mon_w, double mon_h)
{
	double ct = cos(l->theta), st = sin(l->theta);
	double a = l->sigma_major * l->sigma_major, b = l->sigma_minor * l->sigma_minor;
	double su = sqrt(fmax(a * ct * ct + b * st * st, 1e-12)), sv = sqrt(fmax(a * st * st + b * ct * ct, 1e-12));
	double pu = ncdf((mon_w - l->u) / su) - ncdf(-l->u / su);
	double pv = ncdf((mon_h - l->v) / sv) - ncdf(-l->v / sv);
	double q = pu * pv;
	return isfinite(q) ? fmin(fmax(q, 0), 1) : 0;
}

void em_pack(const struct em_fit *f, float *px)
{
	memset(px, 0, EM_CHANNELS * sizeof(float));
	for (int l = 0; l < f->count && l < EM_MAX_LOBES; l++) {
		const struct em_lobe *lo = &f->lobe[l];
		float *q = px + EM_CH_LOBE * l;
		q[0] = (float)lo->a[0];
		q[1] = (float)lo->a[1];
		q[2] = (float)lo->a[2];
		q[3] = (float)lo->u;
		q[4] = (float)lo->v;
		q[5] = (float)lo->sigma_major;
		q[6] = (float)lo->sigma_minor;
		q[7] = (float)lo->theta;
	}
	for (int i = 0; i < EM_CH_RESIDUAL; i++)
		if (!isfinite(px[i]) || fabsf(px[i]) > 1e30f) { /* never write a non-finite matte */
			memset(px, 0, EM_CH_RESIDUAL * sizeof(float));
			px[EM_CH_RESIDUAL] = isfinite(f->residual) ? (float)f->residual : EM_RESIDUAL_SATURATED;
			px[EM_CH_COUNT] = 0;
			px[EM_CH_DU] = px[EM_CH_DV] = -1;
			return;
		}
	px[EM_CH_RESIDUAL] = isfinite(f->residual) ? (float)f->residual : (float)EM_RESIDUAL_SATURATED;
	px[EM_CH_COUNT] = (float)f->count;
	px[EM_CH_DU] = -1;
	px[EM_CH_DV] = -1;
}

void em_unpack(const float *px, struct em_fit *f)
{
	memset(f, 0, sizeof(*f));
	f->count = (int)px[EM_CH_COUNT];
	if (f->count < 0 || f->count > EM_MAX_LOBES || !isfinite(px[EM_CH_COUNT]))
		f->count = 0;
	f->residual = px[EM_CH_RESIDUAL];
	for (int l = 0; l < f->count; l++) {
		const float *q = px + EM_CH_LOBE * l;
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
