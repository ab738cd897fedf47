/*
 * serve — `scansim serve`: every simulated device of the rig in one process,
 * on its real protocol, until SIGTERM or SIGINT (DESIGN §8, issue 3):
 *   cameras      Aravis fake GigE Vision cameras on the rig addresses (sim_camera.h)
 *   turntables   Modbus TCP servers on the rig ports, or RTU on a pty (sim_turntable.h)
 *   light array  a uDMX USB device in a umockdev testbed (sim_lights.h)
 *   backdrops    POSIX shm framebuffers, drivers/backdrop-shm.md (sim_backdrop.h)
 *   faults       --faults schedule and a control socket (sim_faults.h)
 *
 * Run it (and every client) inside tests/sim/netns.sh, which gives the six
 * camera addresses. When everything listens, the endpoints are written to
 * the ready file (atomically) and printed on stdout as one JSON line:
 *   {"pid": N, "time_scale": F,
 *    "cameras": [{"serial": "VT-GV00", "address": "127.0.0.2"}, ...],
 *    "turntables": {"object": "tcp:127.0.0.1:1502", "lights": "rtu:/dev/pts/3"},
 *    "light_array": {"umockdev_dir": DIR, "devnode": "/dev/bus/usb/001/001",
 *                    "vid": "16c0", "pid": "05dc",
 *                    "env": "LD_PRELOAD=libumockdev-preload.so.0 UMOCKDEV_DIR=DIR"},
 *    "backdrops": [{"monitor": "back", "shm": "/vitrine-sim4711-back", "width": W, "height": H}],
 *    "control": "/tmp/scansim-4711.sock"}
 * On SIGTERM/SIGINT it stops every device and removes what it made: shm
 * segments, the control socket, the umockdev testbed, the ready file.
 *
 * The light array needs this process under libumockdev-preload (hotplug
 * uevents go through libudev): serve re-executes itself with the preload
 * unless --no-usb.
 */
#ifndef VT_SERVE_H
#define VT_SERVE_H

/* argv[0] is "serve" (or anything); options as `scansim serve --help` prints. Returns the exit status. */
int serve_main(int argc, char **argv);

#endif
