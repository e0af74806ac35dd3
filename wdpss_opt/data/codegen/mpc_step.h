/* mpc_step.h: the whole MPC step in C (wdpss_opt.codegen.mpc_step; regenerate, do not edit).
 *
 * The step of wdpss_opt.control.mpc.MPC, from the measured pose, rate and load to the winch
 * forces: linearisation (CasADi-generated), matrix assembly on OSQP's fixed pattern, bounds
 * with the exact first stage, warm start, OSQP (generated, embedded mode 2, static workspace)
 * or, for an MPC with qp="riccati" (MPC_STEP_QP_RICCATI 1), the exact Riccati + active-set
 * solver of mpc_lqp.c (no OSQP), the exact tension check and projection, and the fallback when
 * the QP is not solved. Sizes,
 * the control period and the constants of the MPC it was generated from are in
 * mpc_step_config.h.
 *
 * The reference table (MPC_STEP_N_GRID rows of MPC_STEP_REF_COLS doubles, row-major): per grid
 * point k (time k dt) X_ref (6), Xd_ref (6), u_ref (N_WIRES, the MPC's reference actuation),
 * w_ref (6, the load it believes in at the reference); reference.bin in this folder holds the
 * one of the MPC it was generated from. The caller owns the table; mpc_step_init keeps a
 * pointer.
 *
 *   mpc_step_init(table, MPC_STEP_N_GRID);         once (checks the table is finite)
 *   rc = mpc_step(t, X, Xd, w, tau, &info);         every control period
 *
 * t: time (s) of the period (grid index round(t / dt)); X (m, rad), Xd (m/s, rad/s): measured
 * pose and Euler-angle rates; w (N, N m): the load believed to act at (X, Xd) besides gravity
 * (zeros for none); tau (N): winch forces, valid unless rc < 0. Returns MPC_STEP_OK, or
 * MPC_STEP_QP_NOT_SOLVED (OSQP's last iterate, or the LQR law, projected on the tension limits;
 * riccati: the active set not settled within max_iter passes, its last iterate projected;
 * tau is still valid), MPC_STEP_PROJECTION_FAILED (tau = u_ref + du unprojected), or a
 * negative code (bad input: info.bad_field names it; evaluation error; not initialised).
 * One controller per process: the state is static (not thread-safe, no allocation).
 */
#ifndef MPC_STEP_H
#define MPC_STEP_H

#include "mpc_step_config.h"

#define MPC_STEP_OK 0
#define MPC_STEP_QP_NOT_SOLVED 1
#define MPC_STEP_PROJECTION_FAILED 2
#define MPC_STEP_BAD_INPUT (-1)
#define MPC_STEP_EVAL_ERROR (-2)
#define MPC_STEP_NOT_INITIALISED (-3)

#define MPC_STEP_FIELD_NONE 0
#define MPC_STEP_FIELD_T 1
#define MPC_STEP_FIELD_X 2
#define MPC_STEP_FIELD_XD 3
#define MPC_STEP_FIELD_W 4

typedef struct {
    long grid_index; /* j */
    int refreshed;   /* 1: the Jacobians and A were refreshed in this step */
    int qp_status;   /* OSQP's status_val (1: solved); riccati: 1 converged, 2 not; on
                        MPC_STEP_EVAL_ERROR (riccati) the mpc_lqp code: -1 singular Tu,
                        -2 Huu not PD, -3 no stages, -4 bad input; 0 for other errors */
    int iterations;  /* ADMM iterations; riccati: Riccati passes */
    int used_lqr;    /* 1: no finite iterate, the LQR law was projected */
    int bad_field;   /* MPC_STEP_FIELD_* when the step returned MPC_STEP_BAD_INPUT */
} mpc_step_info;

int mpc_step_init(const double *table, long n_grid);
#if MPC_STEP_QP_RICCATI
/* the cap on Riccati passes of the active set per step (default: the MPC's max_iter) */
int mpc_step_set_max_iter(long max_iter);
#endif
int mpc_step(double t, const double X[6], const double Xd[6], const double w[6],
             double tau[MPC_STEP_N_WIRES], mpc_step_info *info);

#endif
