/*
 * simserve — `scansim serve` as its own program until tests/sim/scansim_main.c
 * dispatches "serve" to serve_main() (tests/sim/serve.h). Same options.
 */
#include "tests/sim/serve.h"

int main(int argc, char **argv)
{
	return serve_main(argc, argv);
}
