/*
 * seq_ahead — the render-ahead thread: while the cameras expose a step,
 * the next step's backdrop patterns are rendered (bd_prepare), so that
 * showing them costs a publication, not a render.
 */
#ifndef VT_SEQ_AHEAD_H
#define VT_SEQ_AHEAD_H

#include "daemon/seq_private.h"

/*
 * While the cameras expose a step: render the next step's backdrops ahead
 * (bd_prepare) on the renderer thread, so that showing them costs a
 * publication, not a render. The renderer and the scan thread take turns
 * with the backdrop: seq_show() waits for the renderer first.
 */
struct ahead_job {
	struct sequencer *s;
	uint64_t id;            /* the step after the one being shot */
	size_t at;              /* seq_ahead_kick_at: the exposure (in shooting order) it starts at */
};

void seq_ahead_wait(struct sequencer *s);
void seq_ahead_start(struct sequencer *s);
void seq_ahead_stop(struct sequencer *s);
void seq_ahead_kick_at(void *arg, size_t j);

#endif
