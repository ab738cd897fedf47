#include "workers/em_lobe.h"

#include <math.h>

void em_cov_of_params(const double *x, double *suu, double *svv, double *suv)
{
	double lu = fmin(fmax(x[3], EMS_LOG_SIGMA_MIN), EMS_LOG_SIGMA_MAX);
	double lv = fmin(fmax(x[4], EMS_LOG_SIGMA_MIN), EMS_LOG_SIGMA_MAX);
	double eu = exp(lu), ev = exp(lv);
	*suu = eu * eu;
	*svv = ev * ev;
	*suv = tanh(fmin(fmax(x[5], -8), 8)) * eu * ev;
}

void em_params_from_cov(double suu, double svv, double suv, double *x)
{
	/* positive definite with eigenvalues >= EM_VAR_FLOOR */
	double tr = 0.5 * (suu + svv), df = 0.5 * (suu - svv);
	double rad = sqrt(df * df + suv * suv);
	double l1 = tr + rad, l2 = tr - rad, th = 0.5 * atan2(2 * suv, suu - svv);
	double c = cos(th), s = sin(th);
	l1 = fmin(fmax(l1, EM_VAR_FLOOR), exp(2 * EMS_LOG_SIGMA_MAX));
	l2 = fmin(fmax(l2, EM_VAR_FLOOR), l1);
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
	em_cov_of_params(x, &suu, &svv, &suv);
	double tr = 0.5 * (suu + svv), df = 0.5 * (suu - svv);
	double rad = sqrt(df * df + suv * suv);
	l->u = x[1];
	l->v = x[2];
	l->sigma_major = sqrt(fmax(tr + rad, EM_VAR_FLOOR));
	l->sigma_minor = sqrt(fmax(tr - rad, EM_VAR_FLOOR));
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
	em_params_from_cov(a2 * c * c + b2 * s * s, a2 * s * s + b2 * c * c, (a2 - b2) * c * s, x);
}

void em_lobe_split_round(const double *x, double *pair)
{
	struct em_lobe l;
	em_lobe_from_params(x, &l);
	double a2 = l.sigma_major * l.sigma_major, b2 = l.sigma_minor * l.sigma_minor;
	double d = sqrt(fmax(a2 - b2, 0.25 * a2));
	double c = cos(l.theta), s = sin(l.theta);
	struct em_lobe la = l, lb = l;
	la.sigma_major = lb.sigma_major = l.sigma_minor;
	if (a2 - b2 < 0.25 * a2)
		la.sigma_minor = lb.sigma_minor = la.sigma_major = lb.sigma_major = sqrt(0.75 * b2);
	la.u += d * c, la.v += d * s;
	lb.u -= d * c, lb.v -= d * s;
	em_params_from_lobe(&la, 0.5 * x[0], pair);
	em_params_from_lobe(&lb, 0.5 * x[0], pair + EMS_LOBE_PARAMS);
}

void em_lobe_halves(const double *x, double *pair)
{
	struct em_lobe l;
	em_lobe_from_params(x, &l);
	double d = l.sigma_major * sqrt(2 / M_PI);
	double c = cos(l.theta), s = sin(l.theta);
	struct em_lobe la = l, lb = l;
	la.sigma_major = lb.sigma_major = fmax(l.sigma_major * sqrt(1 - 2 / M_PI), l.sigma_minor);
	la.u += d * c, la.v += d * s;
	lb.u -= d * c, lb.v -= d * s;
	em_params_from_lobe(&la, 0.5 * x[0], pair);
	em_params_from_lobe(&lb, 0.5 * x[0], pair + EMS_LOBE_PARAMS);
}

double em_lobe_seen(const struct ems_problem *p, const double *x, double *pred)
{
	ems_predict(p, 1, x, pred, NULL);
	double s = 0;
	for (size_t k = 0; k < p->n; k++)
		if (!p->w || p->w[k] > 0)
			s += pred[k];
	return s;
}

bool em_lobe_unfreeze(const double *x, double *out)
{
	struct em_lobe l;
	em_lobe_from_params(x, &l);
	if (!(l.sigma_minor < EM_UNFREEZE_SIGMA))
		return false;
	l.sigma_major = fmax(l.sigma_major, EM_UNFREEZE_SIGMA);
	l.sigma_minor = fmax(l.sigma_minor, EM_UNFREEZE_SIGMA);
	em_params_from_lobe(&l, x[0], out);
	return true;
}

void em_lobe_merge(const double *xa, const double *xb, double *x)
{
	double A1 = xa[0], A2 = xb[0];
	double ca[3], cb[3], f1 = A1 / (A1 + A2), f2 = 1 - f1;
	em_cov_of_params(xa, &ca[0], &ca[1], &ca[2]);
	em_cov_of_params(xb, &cb[0], &cb[1], &cb[2]);
	double mu = f1 * xa[1] + f2 * xb[1], mv = f1 * xa[2] + f2 * xb[2];
	double ua = xa[1] - mu, va = xa[2] - mv, ub = xb[1] - mu, vb = xb[2] - mv;
	x[0] = A1 + A2;
	x[1] = mu;
	x[2] = mv;
	em_params_from_cov(f1 * (ca[0] + ua * ua) + f2 * (cb[0] + ub * ub), f1 * (ca[1] + va * va) + f2 * (cb[1] + vb * vb),
			   f1 * (ca[2] + ua * va) + f2 * (cb[2] + ub * vb), x);
}

bool em_lobe_plausible(const double *x, double W, double H)
{
	for (int i = 0; i < EMS_LOBE_PARAMS; i++)
		if (!isfinite(x[i]))
			return false;
	struct em_lobe l;
	em_lobe_from_params(x, &l);
	l.a[0] = l.a[1] = l.a[2] = fmin(x[0], EM_AMP_MAX) / 3;
	return x[0] > 0 && em_lobe_valid(&l, W, H);
}

bool em_lobe_clamp(double *x, double W, double H)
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
