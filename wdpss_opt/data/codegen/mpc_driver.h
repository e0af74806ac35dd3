/* mpc_driver.h: what the MPC drivers share (mpc_qp_driver.c, mpc_step_driver.c): the clock,
 * and, where the driver links OSQP (MPC_DRIVER_OSQP defined before this header, after
 * osqp.h), the -e / -n settings.
 * (Copied by wdpss_opt.codegen; do not edit, regenerate instead.) */
#ifndef MPC_DRIVER_H
#define MPC_DRIVER_H

#include <stdio.h>
#include <time.h>

/* Wall-clock nanoseconds (CLOCK_MONOTONIC). */
static inline double mpc_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

#ifdef MPC_DRIVER_OSQP
/* eps_abs = eps_rel = eps when eps > 0, and max_iter when max_iter > 0, by
 * osqp_update_settings; returns 0, or 2 after a message on standard error. */
static inline int mpc_osqp_settings(OSQPSolver *solver, double eps, long max_iter)
{
    OSQPSettings st = *solver->settings;
    if (eps > 0) {
        st.eps_abs = (OSQPFloat)eps;
        st.eps_rel = (OSQPFloat)eps;
    }
    if (max_iter > 0) {
        st.max_iter = (OSQPInt)max_iter;
    }
    if (osqp_update_settings(solver, &st) != 0) {
        fprintf(stderr, "error: OSQP refused the settings eps %g, max_iter %ld\n", eps, max_iter);
        return 2;
    }
    return 0;
}
#endif

#endif
