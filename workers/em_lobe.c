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
