/* mpc_step.c: the whole step of the LTV MPC (wdpss_opt.control.mpc.MPC) in C.
 * (Copied by wdpss_opt.codegen.mpc_step; do not edit, regenerate instead.)
 *
 * Per call, exactly as MPC._step does in Python (see mpc_step.h and docs/codegen.md):
 *   grid index j = min(round(t / dt), N_GRID - H - 1)
 *   dx_0 = error(X, Xd, X_ref,j, Xd_ref,j) (CasADi: the MPC's attitude chart)
 *   t0 = tensions at the measured state under u_ref,j (CasADi)
 *   refresh (first call, or j moved on by lin_every or backwards): Jacobians of the window
 *     (CasADi, held on the lin_every grid), constraint matrix values in CSC order
 *   bounds: dx_0 rows, reference defects (CasADi defect), exact first stage, tension rows
 *   OSQP (generated, static workspace): update l, u (and A), warm start shifted, solve;
 *     or, generated with MPC(qp="riccati") (MPC_STEP_QP_RICCATI), the exact Riccati +
 *     active-set solver of mpc_lqp.c: stage matrices on a refresh, the previous working
 *     set shifted by one stage, Riccati passes until the KKT conditions hold (mpc_lqp.h)
 *   solved: du_0 checked against the exact tension limits, projected if needed;
 *   not solved: last iterate (or the LQR law) projected; tau = u_ref,j + du_0.
 * Static memory only: nothing here allocates.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "mpc_step.h"
#include "mpc_step_lin.h"
#include "mpc_step_model.h"
#if MPC_STEP_QP_RICCATI
#include "mpc_lqp.h"
typedef double qp_float;
#else
#include "osqp.h"
#include "wdpss_mpc_workspace.h"
typedef OSQPFloat qp_float;
#endif

#define NW MPC_STEP_N_WIRES
#define H MPC_STEP_HORIZON
#define NZ MPC_STEP_N
#define NC MPC_STEP_M
#define NXV (12 * (H + 1))
#define LE MPC_STEP_LIN_EVERY
#define NLIN ((H - 1) / LE + 2)
#define LIN_SIZE (72 + 18 * NW + NW * NW)
#define COLS MPC_STEP_REF_COLS
#include "mpc_linalg.h" /* after NW */

/* ---- state (the static workspace) ------------------------------------------------------ */
static const double *ref_table = NULL;
static long j_matrix = -1;            /* grid index of the last matrix refresh, -1: none */
static int have_z = 0;                /* a previous solution to warm-start from */
static qp_float lb[NC], ub[NC];
#if MPC_STEP_QP_RICCATI
static int lqp_max_iter = MPC_STEP_MAX_ITER; /* Riccati passes (mpc_step_set_max_iter) */
static int lqp_code = 0; /* mpc_lqp's last error code (< 0), info->qp_status on an error */
#else
static qp_float z_prev[NZ], y_prev[NC], wx[NZ], wy[NC];
static qp_float Ax[MPC_STEP_NNZ_A];
static double coo[MPC_STEP_NNZ_A];
#endif
static double blk0[LIN_SIZE];         /* Jacobians at the refresh index (stage-0 blocks) */
static long ev_key[H];                /* cache of the reference's defects, tensions per grid */
static double ev_dv[H][6], ev_dq[H][6], ev_t[H][NW];
static long lin_key[NLIN];            /* cache of the Jacobians per coarse grid index */
static double lin_val[NLIN][LIN_SIZE];

/* CasADi work vectors, one set for every generated function (sizes from the model header) */
#define MAXV(a, b) ((a) > (b) ? (a) : (b))
#define MAX5(S)                                                                              \
    MAXV(MAXV(MAXV(wdpss_mpc_lin_##S, wdpss_mpc_eval_##S), MAXV(wdpss_mpc_tu_##S,             \
                                                               wdpss_mpc_error_##S)),          \
         wdpss_mpc_defect_##S)
#define SZ_ARG MAX5(SZ_ARG)
#define SZ_RES MAX5(SZ_RES)
#define SZ_IW MAX5(SZ_IW)
#define SZ_W MAX5(SZ_W)
static const casadi_real *ca_arg[SZ_ARG + 1];
static casadi_real *ca_res[SZ_RES + 1];
static casadi_int ca_iw[SZ_IW + 1];
static casadi_real ca_w[SZ_W + 1];

static const double *row(long g) { return ref_table + (size_t)g * COLS; }
#define XR(g) (row(g))
#define XDR(g) (row(g) + 6)
#define UR(g) (row(g) + 12)
#define WR(g) (row(g) + 12 + NW)

static int all_finite(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

/* f, t = forward dynamics, tensions at (X, Xd, tau, w) */
static int eval_ft(const double *X, const double *Xd, const double *tau, const double *w,
                   double *f, double *t)
{
    ca_arg[0] = X;
    ca_arg[1] = Xd;
    ca_arg[2] = tau;
    ca_arg[3] = w;
    ca_res[0] = f;
    ca_res[1] = t;
    return wdpss_mpc_eval(ca_arg, ca_res, ca_iw, ca_w, 0);
}

/* Jacobians (Fq, Fqd, Fu, Tq, Tqd, Tu, column-major, packed) at grid point g */
static int eval_lin(long g, double *out)
{
    int k;
    ca_arg[0] = XR(g);
    ca_arg[1] = XDR(g);
    ca_arg[2] = UR(g);
    ca_arg[3] = WR(g);
    ca_res[0] = out;
    ca_res[1] = out + 36;
    ca_res[2] = out + 72;
    ca_res[3] = out + 72 + 6 * NW;
    ca_res[4] = out + 72 + 12 * NW;
    ca_res[5] = out + 72 + 18 * NW;
    k = wdpss_mpc_lin(ca_arg, ca_res, ca_iw, ca_w, 0);
    return k;
}

static const double *lin_at(long g, int *rc)
{
    long c = (g / LE) * LE;
    int s = (int)((g / LE) % NLIN);
    if (lin_key[s] != c) {
        if (eval_lin(c, lin_val[s]) != 0) {
            *rc = 1;
        }
        lin_key[s] = c;
    }
    return lin_val[s];
}

/* defect(X, Xd, Xr0, Xdr0, Xr1, Xdr1, tau, w, a, dt) -> dv, dq (the MPC's chart) */
static int defect(const double *X, const double *Xd, long g, const double *tau, const double *w,
                  const double *a, double *dv, double *dq)
{
    ca_arg[0] = X;
    ca_arg[1] = Xd;
    ca_arg[2] = XR(g);
    ca_arg[3] = XDR(g);
    ca_arg[4] = XR(g + 1);
    ca_arg[5] = XDR(g + 1);
    ca_arg[6] = tau;
    ca_arg[7] = w;
    ca_arg[8] = a;
    ca_arg[9] = &mpc_step_dt;
    ca_res[0] = dv;
    ca_res[1] = dq;
    return wdpss_mpc_defect(ca_arg, ca_res, ca_iw, ca_w, 0);
}

/* the reference's defects d^v_g, d^q_g and tensions t_ref,g (cached by grid index) */
static int ref_eval(long g, int *slot)
{
    static const double zero[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    int s = (int)(g % H), rc = 0;
    if (ev_key[s] != g) {
        double f[6];
        rc = eval_ft(XR(g), XDR(g), UR(g), WR(g), f, ev_t[s]);
        rc |= defect(XR(g), XDR(g), g, UR(g), WR(g), zero, ev_dv[s], ev_dq[s]);
        ev_key[s] = g;
    }
    *slot = s;
    return rc;
}

#if MPC_STEP_QP_RICCATI
/* the stage matrices of the window starting at j (MPC._stages) for the Riccati solver */
static int assemble(long j)
{
    const double *lin[H];
    int k, rc = 0;
    for (k = 0; k < H; ++k) {
        lin[k] = lin_at(j + k, &rc);
    }
    if (rc == 0) {
        lqp_code = mpc_lqp_set_stages(lin);
        rc = lqp_code != 0;
    }
    memcpy(blk0, lin_at(j, &rc), sizeof blk0);
    return rc;
}
#else
/* COO values of the constraint matrix for the window starting at j (MPC._assemble), then
 * Ax in CSC order (Ax[p] = coo[perm[p]]). */
static int assemble(long j)
{
    const double dt = mpc_step_dt;
    double *c = coo;
    int k, r, q, rc = 0;
    for (k = 0; k < 12; ++k) {
        *c++ = 1.0;
    }
    for (k = 0; k < H; ++k) {
        const double *L = lin_at(j + k, &rc);
        const double *Fq = L, *Fqd = L + 36, *Fu = L + 72;
        for (r = 0; r < 6; ++r) {
            *c++ = 1.0;
        }
        for (r = 0; r < 6; ++r) {
            for (q = 0; q < 6; ++q) {
                *c++ = -dt * Fq[r + 6 * q];
            }
        }
        for (r = 0; r < 6; ++r) {
            for (q = 0; q < 6; ++q) {
                *c++ = -((r == q ? 1.0 : 0.0) + dt * Fqd[r + 6 * q]);
            }
        }
        for (r = 0; r < 6; ++r) {
            for (q = 0; q < NW; ++q) {
                *c++ = -dt * Fu[r + 6 * q];
            }
        }
        for (r = 0; r < 6; ++r) {
            *c++ = 1.0;
        }
        for (r = 0; r < 6; ++r) {
            *c++ = -1.0;
        }
        for (r = 0; r < 6; ++r) {
            *c++ = -dt;
        }
    }
    for (k = 0; k < H; ++k) {
        const double *L = lin_at(j + k, &rc);
        const double *Tq = L + 72 + 6 * NW, *Tqd = L + 72 + 12 * NW, *Tu = L + 72 + 18 * NW;
        for (r = 0; r < NW; ++r) {
            for (q = 0; q < 6; ++q) {
                *c++ = Tq[r + NW * q];
            }
        }
        for (r = 0; r < NW; ++r) {
            for (q = 0; q < 6; ++q) {
                *c++ = Tqd[r + NW * q];
            }
        }
        for (r = 0; r < NW; ++r) {
            for (q = 0; q < NW; ++q) {
                *c++ = Tu[r + NW * q];
            }
        }
    }
    for (k = 0; k < MPC_STEP_NNZ_A; ++k) {
        Ax[k] = (OSQPFloat)coo[mpc_step_perm[k]];
    }
    memcpy(blk0, lin_at(j, &rc), sizeof blk0);
    return rc;
}

#endif

/* l, u for the window at j with the exact first stage (MPC._bounds) */
static int bounds(long j, const double *dx0, const double *X, const double *Xd,
                  const double *w, const double *t0)
{
    const double *Fq = blk0, *Fqd = blk0 + 36, *Tq = blk0 + 72 + 6 * NW,
                 *Tqd = blk0 + 72 + 12 * NW;
    int k, i, q, rc = 0;
    for (i = 0; i < 12; ++i) {
        lb[i] = ub[i] = dx0[i];
    }
    for (k = 0; k < H; ++k) {
        long g = j + k;
        double dv[6], dq[6], lf[6], tref[NW];
        qp_float *e = lb + 12 + 12 * k, *eu = ub + 12 + 12 * k;
        int sl;
        rc |= ref_eval(g, &sl);
        if (k == 0) {
            for (i = 0; i < 6; ++i) {
                double sum = 0.0;
                for (q = 0; q < 6; ++q) {
                    sum += Fq[i + 6 * q] * dx0[q];
                }
                for (q = 0; q < 6; ++q) {
                    sum += Fqd[i + 6 * q] * dx0[6 + q];
                }
                lf[i] = sum;
            }
            rc |= defect(X, Xd, g, UR(g), w, lf, dv, dq);
            for (i = 0; i < NW; ++i) {
                double lt = 0.0;
                for (q = 0; q < 6; ++q) {
                    lt += Tq[i + NW * q] * dx0[q];
                }
                for (q = 0; q < 6; ++q) {
                    lt += Tqd[i + NW * q] * dx0[6 + q];
                }
                tref[i] = t0[i] - lt;
            }
        } else {
            for (i = 0; i < 6; ++i) {
                dv[i] = ev_dv[sl][i];
            }
            for (i = 0; i < NW; ++i) {
                tref[i] = ev_t[sl][i];
            }
        }
        for (i = 0; i < 6; ++i) {
            e[i] = eu[i] = dv[i];
            e[6 + i] = eu[6 + i] = ev_dq[sl][i]; /* the reference's own kinematic defect */
        }
        for (i = 0; i < NW; ++i) {
            lb[12 + 12 * H + NW * k + i] = mpc_step_lo[i] - tref[i];
            ub[12 + 12 * H + NW * k + i] = mpc_step_hi[i] - tref[i];
        }
    }
    return rc;
}

#if !MPC_STEP_QP_RICCATI
/* warm start: the previous solution shifted by one period (MPC._shift, _shift_dual) */
static void shift(void)
{
    int k, i;
    for (k = 0; k <= H; ++k) {
        int src = k < H ? k + 1 : H;
        for (i = 0; i < 12; ++i) {
            wx[12 * k + i] = z_prev[12 * src + i];
        }
    }
    for (k = 0; k < H; ++k) {
        int src = k < H - 1 ? k + 1 : H - 1;
        for (i = 0; i < NW; ++i) {
            wx[NXV + NW * k + i] = z_prev[NXV + NW * src + i];
        }
    }
    for (i = 0; i < 12; ++i) {
        wy[i] = y_prev[i];
    }
    for (k = 0; k < H; ++k) {
        int src = k < H - 1 ? k + 1 : H - 1;
        for (i = 0; i < 12; ++i) {
            wy[12 + 12 * k + i] = y_prev[12 + 12 * src + i];
        }
        for (i = 0; i < NW; ++i) {
            wy[12 + 12 * H + NW * k + i] = y_prev[12 + 12 * H + NW * src + i];
        }
    }
}

#endif

/* ---- exact projection onto the tension limits ------------------------------------------ */


/* min 1/2 (t - tc)' G (t - tc) subject to lo <= t <= hi, G positive definite: primal active
 * set (exact; at most 2 NW + NW^2 iterations here). state: 0 free, -1 at lo, +1 at hi. */
static int box_qp(const double *G, const double *tc, double *t)
{
    int state[NW], free_idx[NW], i, j, it, nf;
    for (i = 0; i < NW; ++i) {
        t[i] = tc[i];
        state[i] = 0;
        if (t[i] < mpc_step_lo[i]) {
            t[i] = mpc_step_lo[i];
            state[i] = -1;
        } else if (t[i] > mpc_step_hi[i]) {
            t[i] = mpc_step_hi[i];
            state[i] = 1;
        }
    }
    for (it = 0; it < 4 * NW * NW; ++it) {
        double b[NW], p[NW], alpha = 1.0, worst = 0.0;
        int block = -1, release = -1, moved = 0;
        nf = 0;
        for (i = 0; i < NW; ++i) {
            if (state[i] == 0) {
                free_idx[nf++] = i;
            }
        }
        /* free variables: minimiser with the bound ones held, G_FF x_F = G_FF tc_F - G_FB d_B */
        for (i = 0; i < nf; ++i) {
            double s = 0.0;
            int a = free_idx[i];
            for (j = 0; j < NW; ++j) {
                if (state[j] != 0) {
                    s -= G[a + NW * j] * (t[j] - tc[j]);
                }
            }
            b[i] = s;
        }
        if (nf > 0 && mpc_chol_solve(G, free_idx, nf, b, 1) != 0) {
            return 1;
        }
        for (i = 0; i < nf; ++i) {
            int a = free_idx[i];
            p[i] = (tc[a] + b[i]) - t[a];
            if (p[i] != 0.0) {
                moved = 1;
            }
        }
        if (moved) {
            for (i = 0; i < nf; ++i) {
                int a = free_idx[i];
                double lim;
                if (p[i] < 0.0) {
                    lim = (mpc_step_lo[a] - t[a]) / p[i];
                } else if (p[i] > 0.0) {
                    lim = (mpc_step_hi[a] - t[a]) / p[i];
                } else {
                    continue;
                }
                if (lim < alpha) {
                    alpha = lim < 0.0 ? 0.0 : lim;
                    block = i;
                }
            }
            for (i = 0; i < nf; ++i) {
                int a = free_idx[i];
                t[a] = block < 0 ? tc[a] + b[i] : t[a] + alpha * p[i];
            }
            if (block >= 0) {
                int a = free_idx[block];
                state[a] = p[block] < 0.0 ? -1 : 1;
                t[a] = state[a] < 0 ? mpc_step_lo[a] : mpc_step_hi[a];
                continue;
            }
        }
        /* stationary on the free set: multipliers of the bound ones, g = G (t - tc) */
        for (i = 0; i < NW; ++i) {
            double g = 0.0;
            if (state[i] == 0) {
                continue;
            }
            for (j = 0; j < NW; ++j) {
                g += G[i + NW * j] * (t[j] - tc[j]);
            }
            /* at lo the gradient must be >= 0, at hi <= 0 */
            g = state[i] < 0 ? -g : g;
            if (g > worst * (1.0 + 1e-12) && g > 1e-12) {
                worst = g;
                release = i;
            }
        }
        if (release < 0) {
            return 0;
        }
        state[release] = 0;
    }
    return 1;
}

/* MPC._project: nearest du with the exact tension limits met at the measured state.
 * Returns 0 (du kept or projected, within the limits) or 1 (projection failed: du kept). */
static int project(const double *X, const double *Xd, const double *u0, const double *w,
                   const double *t0, double *du)
{
    double tau[NW], f[6], tcv[NW], Tu[NW * NW], B[NW * NW], G[NW * NW], tc[NW], t[NW], x[NW];
    int i, j, k, ok = 1;
    for (i = 0; i < NW; ++i) {
        tau[i] = u0[i] + du[i];
    }
    if (eval_ft(X, Xd, tau, w, f, tcv) != 0) {
        return 1;
    }
    for (i = 0; i < NW; ++i) {
        if (!(tcv[i] >= mpc_step_lo[i] - 1e-9 && tcv[i] <= mpc_step_hi[i] + 1e-9)) {
            ok = 0;
        }
    }
    if (ok) {
        return 0;
    }
    ca_arg[0] = X;
    ca_arg[1] = Xd;
    ca_arg[2] = u0;
    ca_arg[3] = w;
    ca_res[0] = Tu;
    if (wdpss_mpc_tu(ca_arg, ca_res, ca_iw, ca_w, 0) != 0 || mpc_invert(Tu, B) != 0) {
        return 1;
    }
    /* in tension space, t = t0 + Tu du: min |B (t - tc)|^2 over the box, tc = t0 + Tu du */
    for (i = 0; i < NW; ++i) {
        double s = t0[i];
        for (j = 0; j < NW; ++j) {
            s += Tu[i + NW * j] * du[j];
        }
        tc[i] = s;
    }
    for (i = 0; i < NW; ++i) {
        for (j = 0; j < NW; ++j) {
            double s = 0.0;
            for (k = 0; k < NW; ++k) {
                s += B[k + NW * i] * B[k + NW * j];
            }
            G[i + NW * j] = s;
        }
    }
    if (box_qp(G, tc, t) != 0) {
        return 1;
    }
    for (i = 0; i < NW; ++i) {
        double s = 0.0;
        for (j = 0; j < NW; ++j) {
            s += B[i + NW * j] * (t[j] - t0[j]);
        }
        x[i] = s;
    }
    if (!all_finite(x, NW)) {
        return 1;
    }
    for (i = 0; i < NW; ++i) {
        tau[i] = u0[i] + x[i];
    }
    if (eval_ft(X, Xd, tau, w, f, tcv) != 0) {
        return 1;
    }
    for (i = 0; i < NW; ++i) {
        if (!(tcv[i] >= mpc_step_lo[i] - 1e-6 && tcv[i] <= mpc_step_hi[i] + 1e-6)) {
            return 1;
        }
    }
    memcpy(du, x, sizeof x);
    return 0;
}

/* ---- API -------------------------------------------------------------------------------- */
#if MPC_STEP_QP_RICCATI
int mpc_step_set_max_iter(long max_iter)
{
    if (max_iter < 1 || max_iter > 1000000) {
        return MPC_STEP_BAD_INPUT;
    }
    lqp_max_iter = (int)max_iter;
    return MPC_STEP_OK;
}
#endif

int mpc_step_init(const double *table, long n_grid)
{
    int i;
    if (table == NULL || n_grid != MPC_STEP_N_GRID) {
        return MPC_STEP_BAD_INPUT;
    }
    if (!all_finite(table, (int)(MPC_STEP_N_GRID * COLS))) {
        return MPC_STEP_BAD_INPUT;
    }
    ref_table = table;
    j_matrix = -1;
    have_z = 0;
#if MPC_STEP_QP_RICCATI
    mpc_lqp_reset();
#endif
    for (i = 0; i < H; ++i) {
        ev_key[i] = -1;
    }
    for (i = 0; i < NLIN; ++i) {
        lin_key[i] = -1;
    }
    return MPC_STEP_OK;
}

#if !MPC_STEP_QP_RICCATI
/* OSQP: update l, u (and A on a refresh), warm start, solve; du = du_0 of its solution (or
 * the LQR law when it has no finite iterate). Returns 1 on an update error. */
static int osqp_step(const double *dx0, int refresh, double *du, int *solved,
                     int *finite_out, int *qp_status, int *iterations)
{
    OSQPSolver *s = &wdpss_mpc_solver;
    int i, k, finite_z;
    if (osqp_update_data_vec(s, OSQP_NULL, lb, ub) != 0) {
        return 1;
    }
    if (refresh && osqp_update_data_mat(s, OSQP_NULL, OSQP_NULL, 0, Ax, OSQP_NULL,
                                        MPC_STEP_NNZ_A) != 0) {
        return 1;
    }
    if (have_z) {
        shift();
        osqp_warm_start(s, wx, wy);
    }
    osqp_solve(s);
    finite_z = 1;
    for (i = 0; i < NZ; ++i) {
        if (!isfinite((double)s->solution->x[i])) {
            finite_z = 0;
        }
    }
    if (finite_z) {
        for (i = 0; i < NZ; ++i) {
            z_prev[i] = s->solution->x[i];
        }
        for (i = 0; i < NC; ++i) {
            y_prev[i] = s->solution->y[i];
        }
        have_z = 1;
        for (i = 0; i < NW; ++i) {
            du[i] = (double)z_prev[MPC_STEP_DU0 + i];
        }
    } else {
        /* LQR law du = -K dx_0 */
        for (i = 0; i < NW; ++i) {
            double sum = 0.0;
            for (k = 0; k < 12; ++k) {
                sum += mpc_step_K_lqr[12 * i + k] * dx0[k];
            }
            du[i] = -sum;
        }
        have_z = 0;
    }
    *solved = s->info->status_val == OSQP_SOLVED && finite_z;
    *finite_out = finite_z;
    *qp_status = (int)s->info->status_val;
    *iterations = (int)s->info->iter;
    return 0;
}
#endif

int mpc_step(double t, const double X[6], const double Xd[6], const double w[6],
             double tau[MPC_STEP_N_WIRES], mpc_step_info *info)
{
    double dx0[12], f0[6], t0[NW], du[NW];
    const double *u0;
    long j;
    int i, k, refresh, rc = 0, solved, finite_z, qp_status, iterations;
    if (info != NULL) {
        memset(info, 0, sizeof *info);
        info->bad_field = MPC_STEP_FIELD_NONE;
    }
    if (ref_table == NULL) {
        return MPC_STEP_NOT_INITIALISED;
    }
    if (!isfinite(t) || t < -0.5 * mpc_step_dt) {
        if (info != NULL) {
            info->bad_field = MPC_STEP_FIELD_T;
        }
        return MPC_STEP_BAD_INPUT;
    }
    {
        const double *vals[3] = {X, Xd, w};
        for (k = 0; k < 3; ++k) {
            if (!all_finite(vals[k], 6)) {
                if (info != NULL) {
                    info->bad_field = MPC_STEP_FIELD_X + k;
                }
                return MPC_STEP_BAD_INPUT;
            }
        }
    }
    {
        /* round half to even, as Python's round(); clamped before the conversion to long */
        double jd = nearbyint(t / mpc_step_dt);
        j = jd > (double)(MPC_STEP_N_GRID - H - 1) ? (long)(MPC_STEP_N_GRID - H - 1) : (long)jd;
    }
    u0 = UR(j);
    ca_arg[0] = X;
    ca_arg[1] = Xd;
    ca_arg[2] = XR(j);
    ca_arg[3] = XDR(j);
    ca_res[0] = dx0;
    if (wdpss_mpc_error(ca_arg, ca_res, ca_iw, ca_w, 0) != 0 || eval_ft(X, Xd, u0, w, f0, t0) != 0) {
        return MPC_STEP_EVAL_ERROR;
    }
    refresh = j_matrix < 0 || !(j - j_matrix >= 0 && j - j_matrix < LE);
#if MPC_STEP_QP_RICCATI
    lqp_code = 0;
#endif
    if (refresh) {
        /* the refresh index only once the matrices are in place (else: again next period) */
        j_matrix = -1;
        rc |= assemble(j);
        if (rc == 0) {
            j_matrix = j;
        }
    }
    if (rc == 0) {
        rc |= bounds(j, dx0, X, Xd, w, t0);
    }
    if (rc != 0) {
#if MPC_STEP_QP_RICCATI
        if (info != NULL) {
            info->qp_status = lqp_code; /* mpc_lqp's code (singular Tu, not PD), else 0 */
        }
#endif
        return MPC_STEP_EVAL_ERROR;
    }
#if MPC_STEP_QP_RICCATI
    /* exact: Riccati passes over working sets; not converged: the last iterate's du_0 */
    k = mpc_lqp_solve(lb, ub, lqp_max_iter, du, &iterations);
    if (k < 0) {
        if (info != NULL) {
            info->qp_status = k; /* MPC_LQP_NO_STAGES, _BAD_INPUT, _NOT_PD */
        }
        return MPC_STEP_EVAL_ERROR;
    }
    solved = k == 1;
    qp_status = solved ? 1 : 2;
    finite_z = all_finite(du, NW);
    if (!finite_z) {
        return MPC_STEP_EVAL_ERROR;
    }
#else
    if (osqp_step(dx0, refresh, du, &solved, &finite_z, &qp_status, &iterations) != 0) {
        return MPC_STEP_EVAL_ERROR;
    }
#endif
    k = project(X, Xd, u0, w, t0, du);
    for (i = 0; i < NW; ++i) {
        tau[i] = u0[i] + du[i];
    }
    if (info != NULL) {
        info->grid_index = j;
        info->refreshed = refresh;
        info->qp_status = qp_status;
        info->iterations = iterations;
        info->used_lqr = !finite_z;
    }
    if (k != 0) {
        return MPC_STEP_PROJECTION_FAILED;
    }
    return solved ? MPC_STEP_OK : MPC_STEP_QP_NOT_SOLVED;
}
