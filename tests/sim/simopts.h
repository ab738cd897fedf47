/*
 * simopts — the options scansim's commands and `scansim serve` share: which
 * world to trace (--rig, --scene, --size) and how (--spp, --spp-edge,
 * --seed, --threads, --cache), one parser for both, strict numbers
 * (lib/cliarg.h). A program puts SIMOPT_LONG_OPTIONS in its getopt_long
 * table and hands every option to simopt_parse first.
 */
#ifndef VT_SIMOPTS_H
#define VT_SIMOPTS_H

#include <getopt.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"

struct sim_common {
	const char *rig_path;   /* --rig FILE (etc/rig-sim.json) */
	const char *scene_arg;  /* --scene NAME|FILE|none as given; NULL if absent */
	char scene_path[1024];  /* the scene file: tests/sim/scenes/NAME.json or FILE; "" for none */
	bool empty;             /* --scene none: the empty turntable */
	size_t width, height;   /* --size WxH: every camera resampled; 0 = the rig's */
	int spp, spp_edge;      /* --spp, --spp-edge: samples per pixel, inside / at edges (0: default) */
	int threads;            /* --threads (0: all cores) */
	uint64_t seed;          /* --seed (1) */
	const char *cache;      /* --cache DIR (the program's default) */
};

/* getopt_long values of the shared options: SIMOPT_FIRST .. SIMOPT_FIRST + 8. */
#define SIMOPT_FIRST 3000
#define SIMOPT_LONG_OPTIONS                                                                \
	{"rig", required_argument, 0, SIMOPT_FIRST + 0},                                   \
	{"scene", required_argument, 0, SIMOPT_FIRST + 1},                                 \
	{"size", required_argument, 0, SIMOPT_FIRST + 2},                                  \
	{"spp", required_argument, 0, SIMOPT_FIRST + 3},                                   \
	{"spp-edge", required_argument, 0, SIMOPT_FIRST + 4},                              \
	{"seed", required_argument, 0, SIMOPT_FIRST + 5},                                  \
	{"threads", required_argument, 0, SIMOPT_FIRST + 6},                               \
	{"cache", required_argument, 0, SIMOPT_FIRST + 7}

/* Defaults: etc/rig-sim.json, seed 1, cache as given (may be NULL). */
void simopt_defaults(struct sim_common *c, const char *cache);
/*
 * One option from getopt_long: true if it is a shared one (then *rc is 0 or
 * -VT_EUSAGE with err naming the option), false if the caller parses it.
 */
bool simopt_parse(int opt, const char *arg, struct sim_common *c, int *rc, struct vt_err *err);
/* After the options: scene_path and empty from scene_arg. */
void simopt_finish(struct sim_common *c);

#endif
