/* mpc_lqp.h: the MPC's QP by Riccati recursion + primal-dual active set, in C.
 * (Copied by wdpss_opt.codegen.mpc_step for MPC(qp="riccati"); do not edit, regenerate.)
 *
 * The algorithm of wdpss_opt.control.lqp.StageLQP (its docstring has the derivation), same
 * working-set rule, same order, same caps: the tension deviations v_k = C_k x_k + Tu_k du_k are
 * the inputs, the box lt_k <= v_k <= ut_k the only inequality; one Riccati pass per working set,
 * the working set renewed from z = v - g / Huu_ii until the KKT conditions hold (below).
 * Static memory only (sizes from mpc_step_config.h), nothing allocates; one solver per process.
 *
 *   mpc_lqp_reset()                           forget the warm start (mpc_step_init calls it)
 *   mpc_lqp_set_stages(lin)                   per refresh: lin[k] = the MPC's packed Jacobians
 *                                             (Fq, Fqd, Fu, Tq, Tqd, Tu, column-major) of stage k;
 *                                             0, or MPC_LQP_SINGULAR_TU / MPC_LQP_NOT_PD
 *   mpc_lqp_solve(lb, ub, max_iter, du0, &it) per period: lb, ub in OSQP's row layout
 *                                             (dx_0, dynamics rows, tension rows); du0 = the
 *                                             first input; returns 1 converged, 0 not
 *                                             (du0: the last iterate's), < 0 an error (du0
 *                                             untouched, it = 0)
 *
 * Stopping rules (as StageLQP.solve): converged when the KKT conditions hold to
 * tol = MPC_LQP_KKT_TOL (1 + max |v|); a working set equal to one of the last MPC_LQP_HISTORY,
 * or MPC_LQP_PDAS_PASSES passes, switch to single pivots (the first violated input only); a
 * repeat in that mode or max_iter passes: not converged. The MPC_LQP_* constants come from
 * mpc_step_config.h, written from wdpss_opt.control.lqp (one home).
 */
#ifndef MPC_LQP_H
#define MPC_LQP_H

#include "mpc_step_config.h"

#define MPC_LQP_SINGULAR_TU (-1) /* a stage's Tu is singular or too ill-conditioned */
#define MPC_LQP_NOT_PD (-2)      /* a stage Hessian Huu is not positive definite */
#define MPC_LQP_NO_STAGES (-3)   /* mpc_lqp_solve before mpc_lqp_set_stages */
#define MPC_LQP_BAD_INPUT (-4)   /* max_iter < 1, x0 / offsets not finite, a NaN bound, */
                                 /* lt = +inf, ut = -inf or lt > ut */

#if !defined(MPC_LQP_TU_COND_MAX) || !defined(MPC_LQP_KKT_TOL) || \
    !defined(MPC_LQP_HISTORY) || !defined(MPC_LQP_PDAS_PASSES)
#error "mpc_step_config.h must define MPC_LQP_TU_COND_MAX, _KKT_TOL, _HISTORY, _PDAS_PASSES"
#endif

void mpc_lqp_reset(void);
int mpc_lqp_set_stages(const double *const lin[MPC_STEP_HORIZON]);
int mpc_lqp_solve(const double *lb, const double *ub, int max_iter,
                  double du0[MPC_STEP_N_WIRES], int *iterations);

#endif
