#include "tests/sim/simopts.h"

#include <stdio.h>
#include <string.h>

#include "lib/cliarg.h"

void simopt_defaults(struct sim_common *c, const char *cache)
{
	memset(c, 0, sizeof(*c));
	c->rig_path = "etc/rig-sim.json";
	c->seed = 1;
	c->cache = cache;
}

bool simopt_parse(int opt, const char *arg, struct sim_common *c, int *rc, struct vt_err *err)
{
	*rc = 0;
	switch (opt) {
	case SIMOPT_FIRST + 0: c->rig_path = arg; return true;
	case SIMOPT_FIRST + 1: c->scene_arg = arg; return true;
	case SIMOPT_FIRST + 2: *rc = cliarg_size("--size", arg, 16384, &c->width, &c->height, err); return true;
	case SIMOPT_FIRST + 3: *rc = cliarg_int("--spp", arg, 1, 65536, &c->spp, err); return true;
	case SIMOPT_FIRST + 4: *rc = cliarg_int("--spp-edge", arg, 1, 65536, &c->spp_edge, err); return true;
	case SIMOPT_FIRST + 5: *rc = cliarg_u64("--seed", arg, UINT64_MAX, &c->seed, err); return true;
	case SIMOPT_FIRST + 6: *rc = cliarg_int("--threads", arg, 1, 256, &c->threads, err); return true;
	case SIMOPT_FIRST + 7: c->cache = arg; return true;
	default: return false;
	}
}

void simopt_finish(struct sim_common *c)
{
	c->empty = false;
	c->scene_path[0] = 0;
	if (!c->scene_arg)
		return;
	if (!strcmp(c->scene_arg, "none"))
		c->empty = true;
	else if (strchr(c->scene_arg, '/') || strstr(c->scene_arg, ".json"))
		snprintf(c->scene_path, sizeof(c->scene_path), "%s", c->scene_arg);
	else
		snprintf(c->scene_path, sizeof(c->scene_path), "tests/sim/scenes/%s.json", c->scene_arg);
}
