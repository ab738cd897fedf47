/* em_sweepset: the sweeps of a capture set grouped by direction (em_sweepset.h). */
#include "workers/em_sweepset.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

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
	double gd[EM_MAX_GROUPS][3];
	int rc = 0;

	memset(ss, 0, sizeof(*ss));
	if (n < 4)
		return vt_errf(err, -VT_EMISSING, "envmatte: %zu sweeps; at least 4 needed", n);
	if (!(mon_w > 0 && mon_h > 0 && isfinite(mon_w) && isfinite(mon_h)))
		return vt_errf(err, -VT_ERANGE, "envmatte: monitor size %gx%g", mon_w, mon_h);
	ss->sweep = malloc(n * sizeof(*ss->sweep));
	ss->order = malloc(n * sizeof(size_t));
	gid = malloc(n * sizeof(size_t));
	ss->group_start = malloc((EM_MAX_GROUPS + 1) * sizeof(size_t));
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
			if (gid_n == EM_MAX_GROUPS) {
				rc = vt_errf(err, -VT_ERANGE, "envmatte: more than %d sweep directions",
					     EM_MAX_GROUPS);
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

double em_sweepset_min_var(const struct em_sweepset *ss)
{
	double sp2 = INFINITY;
	for (size_t k = 0; k < ss->n; k++)
		sp2 = fmin(sp2, ss->sweep[k].sigma2);
	return sp2;
}
