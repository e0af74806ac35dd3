/* mpc_lqp.h: the MPC's QP by Riccati recursion + primal-dual active set, in C.
 * (Copied by wdpss_opt.codegen.mpc_step for MPC(qp="riccati"); do not edit, regenerate.)
 *
 * The algorithm of wdpss_opt.control.lqp.StageLQP (its docstring has the derivation), same
 * working-set rule, same order, same caps: the tension deviations v_k = C_k x_k + Tu_k du_k are
 * the inputs, the box lt_k <= v_k <= ut_k the only inequality; one Riccati pass per working set,
 * the working set renewed from z = v - g / Huu_ii until it repeats or after max_iter passes.
 * Static memory only (sizes from mpc_step_config.h), nothing allocates; one solver per process.
 *
 *   mpc_lqp_reset()                           forget the warm start (mpc_step_init calls it)
 *   mpc_lqp_set_stages(lin)                   per refresh: lin[k] = the MPC's packed Jacobians
 *                                             (Fq, Fqd, Fu, Tq, Tqd, Tu, column-major) of stage k;
 *                                             0, or MPC_LQP_SINGULAR_TU / MPC_LQP_NOT_PD
 *   mpc_lqp_solve(lb, ub, max_iter, du0, &it) per period: lb, ub in OSQP's row layout
 *                                             (dx_0, dynamics rows, tension rows); du0 = the
 *                                             first input; returns 1 converged, 0 not
 *                                             (du0: the last iterate's), < 0 an error
 */
#ifndef MPC_LQP_H
#define MPC_LQP_H

#include "mpc_step_config.h"

#define MPC_LQP_SINGULAR_TU (-1) /* a stage's Tu is singular or too ill-conditioned */
#define MPC_LQP_NOT_PD (-2)      /* a stage Hessian Huu is not positive definite */
#define MPC_LQP_NO_STAGES (-3)   /* mpc_lqp_solve before mpc_lqp_set_stages */
#define MPC_LQP_TU_COND_MAX 1e10 /* largest accepted 1-norm condition number of Tu */

void mpc_lqp_reset(void);
int mpc_lqp_set_stages(const double *const lin[MPC_STEP_HORIZON]);
int mpc_lqp_solve(const double *lb, const double *ub, int max_iter,
                  double du0[MPC_STEP_N_WIRES], int *iterations);

#endif
