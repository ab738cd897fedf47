#include "lib/cliarg.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

/* Decimal digits s[0..n) as a value <= max; false if empty, not digits or above max. */
static bool digits(const char *s, size_t n, uint64_t max, uint64_t *out)
{
	uint64_t v = 0;

	if (!n)
		return false;
	for (size_t i = 0; i < n; i++) {
		unsigned d = (unsigned)(s[i] - '0');
		if (d > 9 || v > max / 10 || d > max - v * 10)
			return false;
		v = v * 10 + d;
	}
	*out = v;
	return true;
}

int cliarg_size(const char *opt, const char *s, size_t max, size_t *w, size_t *h,
		struct vt_err *err)
{
	const char *x = s ? strchr(s, 'x') : NULL;
	uint64_t a, b;

	if (!x || !digits(s, (size_t)(x - s), max, &a) || !digits(x + 1, strlen(x + 1), max, &b) ||
	    !a || !b)
		return vt_errf(err, -VT_EUSAGE, "%s %s: expected WxH, each 1..%zu (digits only)", opt,
			       s ? s : "(missing)", max);
	*w = (size_t)a;
	*h = (size_t)b;
	return 0;
}

int cliarg_u64(const char *opt, const char *s, uint64_t hi, uint64_t *v, struct vt_err *err)
{
	uint64_t u;

	if (!s || !digits(s, strlen(s), hi, &u))
		return vt_errf(err, -VT_EUSAGE, "%s %s: expected an integer 0..%llu", opt,
			       s ? s : "(missing)", (unsigned long long)hi);
	*v = u;
	return 0;
}

int cliarg_long(const char *opt, const char *s, long lo, long hi, long *v, struct vt_err *err)
{
	bool neg = s && s[0] == '-';
	uint64_t u, lim = neg ? (lo < 0 ? (uint64_t)(-(lo + 1)) + 1 : 0) : (hi > 0 ? (uint64_t)hi : 0);
	long r;

	if (!s || !digits(s + neg, strlen(s + neg), lim, &u))
		goto bad;
	r = neg ? (u ? -(long)(u - 1) - 1 : 0) : (long)u;
	if (r < lo || r > hi)
		goto bad;
	*v = r;
	return 0;
bad:
	return vt_errf(err, -VT_EUSAGE, "%s %s: expected an integer %ld..%ld", opt,
		       s ? s : "(missing)", lo, hi);
}

int cliarg_int(const char *opt, const char *s, int lo, int hi, int *v, struct vt_err *err)
{
	long l;
	int rc = cliarg_long(opt, s, lo, hi, &l, err);

	if (!rc)
		*v = (int)l;
	return rc;
}

/* s[0..n) is a decimal number: [+-] (D+ [. D*] | . D+) [(e|E) [+-] D+]. */
static bool decimal(const char *s, size_t n)
{
	size_t i = 0, int_d = 0, frac_d = 0, exp_d = 0;

	if (i < n && (s[i] == '+' || s[i] == '-'))
		i++;
	while (i < n && s[i] >= '0' && s[i] <= '9')
		i++, int_d++;
	if (i < n && s[i] == '.') {
		i++;
		while (i < n && s[i] >= '0' && s[i] <= '9')
			i++, frac_d++;
	}
	if (!int_d && !frac_d)
		return false;
	if (i < n && (s[i] == 'e' || s[i] == 'E')) {
		i++;
		if (i < n && (s[i] == '+' || s[i] == '-'))
			i++;
		while (i < n && s[i] >= '0' && s[i] <= '9')
			i++, exp_d++;
		if (!exp_d)
			return false;
	}
	return i == n;
}

/* The number s[0..n) (n < 64) in [lo, hi]; false if it is not one. */
static bool number(const char *s, size_t n, double lo, double hi, double *out)
{
	char buf[64], *end;
	double d;

	if (n >= sizeof(buf) || !decimal(s, n))
		return false;
	memcpy(buf, s, n);
	buf[n] = 0;
	errno = 0;
	d = strtod(buf, &end);
	if (end != buf + n || !isfinite(d) || !(d >= lo && d <= hi))
		return false;
	*out = d;
	return true;
}

int cliarg_double(const char *opt, const char *s, double lo, double hi, double *v,
		  struct vt_err *err)
{
	double d;

	if (!s || !number(s, strlen(s), lo, hi, &d))
		return vt_errf(err, -VT_EUSAGE, "%s %s: expected a number in [%.10g, %.10g]", opt,
			       s ? s : "(missing)", lo, hi);
	*v = d;
	return 0;
}

int cliarg_list(const char *opt, const char *s, size_t n, const double *lo, const double *hi,
		const char *names, double *v, struct vt_err *err)
{
	double tmp[16];
	const char *p = s;
	size_t commas = 0;

	for (const char *c = s; c && *c; c++)
		commas += *c == ',';
	if (!names)
		names = "a list";
	if (!s || n < 1 || n > 16 || commas != n - 1)
		return vt_errf(err, -VT_EUSAGE, "%s %s: expected %s (%zu numbers joined by ',')", opt,
			       s ? s : "(missing)", names, n);
	for (size_t i = 0; i < n; i++) {
		const char *c = strchr(p, ',');
		size_t len = c ? (size_t)(c - p) : strlen(p);
		if (!number(p, len, lo[i], hi[i], &tmp[i]))
			return vt_errf(err, -VT_EUSAGE,
				       "%s %s: expected %s (%zu numbers joined by ','); number %zu "
				       "must be in [%.10g, %.10g]",
				       opt, s, names, n, i + 1, lo[i], hi[i]);
		p += len + 1;
	}
	memcpy(v, tmp, n * sizeof(*v));
	return 0;
}
