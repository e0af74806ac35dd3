/* mpc_lqp.c: the MPC's QP by Riccati recursion + primal-dual active set (see mpc_lqp.h and
 * wdpss_opt/control/lqp.py, whose steps this follows one for one).
 * (Copied by wdpss_opt.codegen.mpc_step; do not edit, regenerate instead.)
 *
 * All matrices here are row-major. Stage k: state x (12) = (dq, dqd), input v (NW) = tension
 * deviation (N); x_{k+1} = Abar x + Bbar v + e, stage cost 1/2 x'Qbar x + v'Sbar x +
 * 1/2 v'Rbar v, terminal 1/2 x'(diag(q) + P_term) x. Static memory only.
 */
#include <math.h>
#include <string.h>

#include "mpc_lqp.h"

#define NX 12
#define NW MPC_STEP_N_WIRES
#define H MPC_STEP_HORIZON
#define FREE 0
#define LOWER (-1)
#define UPPER 1
#include "mpc_linalg.h" /* after NW */

/* ---- stage matrices and the empty-working-set factor (set per refresh) ------------------ */
static int ready = 0;
static double Abar[H][NX * NX], Bbar[H][NX * NW], Rbar[H][NW * NW], Sbar[H][NW * NX];
static double Qbar[H][NX * NX], Gm[H][NW * NW], Cm[H][NW * NX];
static double P0[H + 1][NX * NX], K0[H][NW * NX], Kf0[H][NW * NX], Acl0[H][NX * NX];
static double Huu0[H][NW * NW], Hux0[H][NW * NX];
/* ---- per period ------------------------------------------------------------------------- */
static signed char ws[H][NW], nws[H][NW];
static signed char hist[MPC_LQP_HISTORY][H][NW]; /* the last working sets (cycle check) */
static int nhist = 0, hpos = 0;
static int have_ws = 0;
static double x0v[NX], ev[H][NX], lt[H][NW], ut[H][NW];
static double Kw[H][NW * NX], kw[H][NW], Huuw[H][NW * NW], Huxw[H][NW * NX], huw[H][NW];
static const double *Kp[H], *Huup[H], *Huxp[H];
static double xs[H + 1][NX], vs[H][NW], gs[H][NW];

/* C (m x n) = A (m x k) B (k x n) */
static void mm(const double *A, const double *B, double *C, int m, int k, int n)
{
    int i, j, l;
    for (i = 0; i < m; ++i) {
        for (j = 0; j < n; ++j) {
            double s = 0.0;
            for (l = 0; l < k; ++l) {
                s += A[i * k + l] * B[l * n + j];
            }
            C[i * n + j] = s;
        }
    }
}

/* C (m x n) = A' B, A (k x m), B (k x n) */
static void mtm(const double *A, const double *B, double *C, int m, int k, int n)
{
    int i, j, l;
    for (i = 0; i < m; ++i) {
        for (j = 0; j < n; ++j) {
            double s = 0.0;
            for (l = 0; l < k; ++l) {
                s += A[l * m + i] * B[l * n + j];
            }
            C[i * n + j] = s;
        }
    }
}

/* y (m) = A (m x n) x, or A' x with A (n x m) when trans */
static void mv(const double *A, const double *x, double *y, int m, int n, int trans)
{
    int i, l;
    for (i = 0; i < m; ++i) {
        double s = 0.0;
        for (l = 0; l < n; ++l) {
            s += (trans ? A[l * m + i] : A[i * n + l]) * x[l];
        }
        y[i] = s;
    }
}


static double norm1(const double *A)
{
    double best = 0.0;
    int i, j;
    for (j = 0; j < NW; ++j) {
        double s = 0.0;
        for (i = 0; i < NW; ++i) {
            s += fabs(A[i * NW + j]);
        }
        best = s > best ? s : best;
    }
    return best;
}


/* ---- matrices ----------------------------------------------------------------------------- */
/* Ad, Bd (MPC._discrete), C = [Tq Tqd], Tu of one stage from the packed column-major blocks */
static void stage_blocks(const double *L, double *Ad, double *Bd, double *C, double *Tu)
{
    const double dt = mpc_step_dt;
    const double *Fq = L, *Fqd = L + 36, *Fu = L + 72, *Tq = L + 72 + 6 * NW,
                 *Tqd = L + 72 + 12 * NW, *T = L + 72 + 18 * NW;
    double Av[6][NX];
    int r, q;
    for (r = 0; r < 6; ++r) {
        for (q = 0; q < 6; ++q) {
            Av[r][q] = dt * Fq[r + 6 * q];
            Av[r][6 + q] = (r == q ? 1.0 : 0.0) + dt * Fqd[r + 6 * q];
        }
    }
    for (r = 0; r < 6; ++r) {
        for (q = 0; q < NX; ++q) {
            Ad[r * NX + q] = (q == r ? 1.0 : 0.0) + dt * Av[r][q];
            Ad[(6 + r) * NX + q] = Av[r][q];
        }
        for (q = 0; q < NW; ++q) {
            double bv = dt * Fu[r + 6 * q];
            Bd[r * NW + q] = dt * bv;
            Bd[(6 + r) * NW + q] = bv;
        }
    }
    for (r = 0; r < NW; ++r) {
        for (q = 0; q < 6; ++q) {
            C[r * NX + q] = Tq[r + NW * q];
            C[r * NX + 6 + q] = Tqd[r + NW * q];
        }
        for (q = 0; q < NW; ++q) {
            Tu[r * NW + q] = T[r + NW * q];
        }
    }
}

/* Riccati factor of the empty working set (StageLQP._factor_free) */
static int factor_free(void)
{
    static double PB[NX * NW], rhs[NW * 2 * NX], AP[NX * NX], Pk[NX * NX], HK[NX * NX];
    static double BK[NX * NX];
    int F[NW], k, i, j;
    for (i = 0; i < NW; ++i) {
        F[i] = i;
    }
    for (i = 0; i < NX * NX; ++i) {
        P0[H][i] = mpc_step_P_term[i];
    }
    for (i = 0; i < NX; ++i) {
        P0[H][i * NX + i] += mpc_step_qdiag[i];
    }
    for (k = H - 1; k >= 0; --k) {
        const double *A = Abar[k], *B = Bbar[k], *P = P0[k + 1];
        mm(P, B, PB, NX, NX, NW);
        mtm(B, PB, Huu0[k], NW, NX, NW);
        for (i = 0; i < NW * NW; ++i) {
            Huu0[k][i] += Rbar[k][i];
        }
        mtm(PB, A, Hux0[k], NW, NX, NX);
        for (i = 0; i < NW * NX; ++i) {
            Hux0[k][i] += Sbar[k][i];
        }
        for (i = 0; i < NW; ++i) {
            for (j = 0; j < NX; ++j) {
                rhs[i * 2 * NX + j] = Hux0[k][i * NX + j];
                rhs[i * 2 * NX + NX + j] = B[j * NW + i];
            }
        }
        if (mpc_chol_solve(Huu0[k], F, NW, rhs, 2 * NX) != 0) {
            return MPC_LQP_NOT_PD;
        }
        for (i = 0; i < NW; ++i) {
            for (j = 0; j < NX; ++j) {
                K0[k][i * NX + j] = -rhs[i * 2 * NX + j];
                Kf0[k][i * NX + j] = -rhs[i * 2 * NX + NX + j];
            }
        }
        mtm(A, P, AP, NX, NX, NX);
        mm(AP, A, Pk, NX, NX, NX);
        mtm(Hux0[k], K0[k], HK, NX, NW, NX);
        mm(B, K0[k], BK, NX, NW, NX);
        for (i = 0; i < NX; ++i) {
            for (j = 0; j < NX; ++j) {
                Pk[i * NX + j] += Qbar[k][i * NX + j] + HK[i * NX + j];
                Acl0[k][i * NX + j] = A[i * NX + j] + BK[i * NX + j];
            }
        }
        for (i = 0; i < NX; ++i) {
            for (j = 0; j < NX; ++j) {
                P0[k][i * NX + j] = 0.5 * (Pk[i * NX + j] + Pk[j * NX + i]);
            }
        }
    }
    return 0;
}

void mpc_lqp_reset(void)
{
    have_ws = 0;
}

int mpc_lqp_set_stages(const double *const lin[H])
{
    static double Ad[NX * NX], Bd[NX * NW], Tu[NW * NW], GtG[NW * NW], NG[NW * NW];
    static double GC[NW * NX];
    static double BC[NX * NX], CGC[NX * NX];
    const double r = mpc_step_r;
    int k, i, j;
    ready = 0;
    for (k = 0; k < H; ++k) {
        stage_blocks(lin[k], Ad, Bd, Cm[k], Tu);
        if (mpc_invert(Tu, Gm[k]) != 0) {
            return MPC_LQP_SINGULAR_TU;
        }
        {
            double c = norm1(Tu) * norm1(Gm[k]);
            if (!(c <= MPC_LQP_TU_COND_MAX)) {
                return MPC_LQP_SINGULAR_TU;
            }
        }
        mtm(Gm[k], Gm[k], GtG, NW, NW, NW);
        mm(Bd, Gm[k], Bbar[k], NX, NW, NW);
        mm(Bbar[k], Cm[k], BC, NX, NW, NX);
        for (i = 0; i < NX * NX; ++i) {
            Abar[k][i] = Ad[i] - BC[i];
        }
        for (i = 0; i < NW * NW; ++i) {
            Rbar[k][i] = r * GtG[i];
            NG[i] = -r * GtG[i];
        }
        mm(NG, Cm[k], Sbar[k], NW, NW, NX); /* (-r G'G) C */
        mm(GtG, Cm[k], GC, NW, NW, NX);
        mtm(Cm[k], GC, CGC, NX, NW, NX);
        for (i = 0; i < NX; ++i) {
            for (j = 0; j < NX; ++j) {
                double q = (k > 0 && i == j) ? mpc_step_qdiag[i] : 0.0;
                Qbar[k][i * NX + j] = q + r * CGC[i * NX + j];
            }
        }
    }
    k = factor_free();
    ready = k == 0;
    return k;
}

/* ---- one working set: a backward Riccati pass and a forward rollout (StageLQP.riccati) --- */
static int riccati_pass(void)
{
    static double P[NX * NX], Pn[NX * NX], PB[NX * NW], AP[NX * NX], HK[NX * NX];
    static double HuuK[NW * NX], KHK[NX * NX], rhs[NW * (NX + 1)];
    double p[NX], s[NX], pn[NX], tmp[NX], Hk[NW], b[NW];
    int F[NW], W[NW], k, i, j, c, nf, nw, dirty = 0;
    const double *Pc = P0[H];
    memset(p, 0, sizeof p);
    for (k = H - 1; k >= 0; --k) {
        const double *A = Abar[k], *B = Bbar[k];
        int anyfixed = 0;
        mv(Pc, ev[k], s, NX, NX, 0);
        for (i = 0; i < NX; ++i) {
            s[i] += p[i];
        }
        mv(B, s, huw[k], NW, NX, 1);
        for (i = 0; i < NW; ++i) {
            anyfixed |= ws[k][i] != FREE;
        }
        if (!dirty && !anyfixed) {
            Kp[k] = K0[k];
            Huup[k] = Huu0[k];
            Huxp[k] = Hux0[k];
            mv(Kf0[k], s, kw[k], NW, NX, 0);
            mv(Acl0[k], s, p, NX, NX, 1);
            Pc = P0[k];
            continue;
        }
        dirty = 1;
        mm(Pc, B, PB, NX, NX, NW);
        mtm(B, PB, Huuw[k], NW, NX, NW);
        for (i = 0; i < NW * NW; ++i) {
            Huuw[k][i] += Rbar[k][i];
        }
        mtm(PB, A, Huxw[k], NW, NX, NX);
        for (i = 0; i < NW * NX; ++i) {
            Huxw[k][i] += Sbar[k][i];
        }
        nf = nw = 0;
        for (i = 0; i < NW; ++i) {
            b[i] = ws[k][i] == UPPER ? ut[k][i] : lt[k][i];
            if (ws[k][i] == FREE) {
                F[nf++] = i;
            } else {
                W[nw++] = i;
            }
        }
        memset(Kw[k], 0, sizeof Kw[k]);
        for (i = 0; i < NW; ++i) {
            kw[k][i] = ws[k][i] != FREE ? b[i] : 0.0;
        }
        if (nf > 0) {
            for (i = 0; i < nf; ++i) {
                double t = 0.0;
                for (j = 0; j < nw; ++j) {
                    t += Huuw[k][F[i] * NW + W[j]] * b[W[j]];
                }
                for (c = 0; c < NX; ++c) {
                    rhs[i * (NX + 1) + c] = Huxw[k][F[i] * NX + c];
                }
                rhs[i * (NX + 1) + NX] = t + huw[k][F[i]];
            }
            if (mpc_chol_solve(Huuw[k], F, nf, rhs, NX + 1) != 0) {
                return MPC_LQP_NOT_PD;
            }
            for (i = 0; i < nf; ++i) {
                for (c = 0; c < NX; ++c) {
                    Kw[k][F[i] * NX + c] = -rhs[i * (NX + 1) + c];
                }
                kw[k][F[i]] = -rhs[i * (NX + 1) + NX];
            }
        }
        /* P_k = Qbar + A'PA + Hux'K + K'Hux + K'Huu K,  p_k = A's + K'hu + Hux'k + K'Huu k */
        mtm(A, Pc, AP, NX, NX, NX);
        mm(AP, A, Pn, NX, NX, NX);
        mtm(Huxw[k], Kw[k], HK, NX, NW, NX);
        mm(Huuw[k], Kw[k], HuuK, NW, NW, NX);
        mtm(Kw[k], HuuK, KHK, NX, NW, NX);
        for (i = 0; i < NX; ++i) {
            for (j = 0; j < NX; ++j) {
                Pn[i * NX + j] += Qbar[k][i * NX + j] + HK[i * NX + j] + HK[j * NX + i] +
                                  KHK[i * NX + j];
            }
        }
        mv(A, s, pn, NX, NX, 1);
        mv(Kw[k], huw[k], tmp, NX, NW, 1);
        for (i = 0; i < NX; ++i) {
            pn[i] += tmp[i];
        }
        mv(Huxw[k], kw[k], tmp, NX, NW, 1);
        for (i = 0; i < NX; ++i) {
            pn[i] += tmp[i];
        }
        mv(Huuw[k], kw[k], Hk, NW, NW, 0);
        mv(Kw[k], Hk, tmp, NX, NW, 1);
        for (i = 0; i < NX; ++i) {
            p[i] = pn[i] + tmp[i];
        }
        for (i = 0; i < NX; ++i) {
            for (j = 0; j < NX; ++j) {
                P[i * NX + j] = 0.5 * (Pn[i * NX + j] + Pn[j * NX + i]);
            }
        }
        Pc = P;
        Kp[k] = Kw[k];
        Huup[k] = Huuw[k];
        Huxp[k] = Huxw[k];
    }
    memcpy(xs[0], x0v, sizeof x0v);
    for (k = 0; k < H; ++k) {
        double g[NW], t2[NW];
        int anyfixed = 0;
        mv(Kp[k], xs[k], vs[k], NW, NX, 0);
        for (i = 0; i < NW; ++i) {
            vs[k][i] += kw[k][i];
            anyfixed |= ws[k][i] != FREE;
        }
        memset(gs[k], 0, sizeof gs[k]);
        if (anyfixed) {
            mv(Huup[k], vs[k], g, NW, NW, 0);
            mv(Huxp[k], xs[k], t2, NW, NX, 0);
            for (i = 0; i < NW; ++i) {
                if (ws[k][i] != FREE) {
                    gs[k][i] = g[i] + t2[i] + huw[k][i];
                }
            }
        }
        mv(Abar[k], xs[k], xs[k + 1], NX, NX, 0);
        mv(Bbar[k], vs[k], tmp, NX, NW, 0);
        for (i = 0; i < NX; ++i) {
            xs[k + 1][i] += tmp[i] + ev[k][i];
        }
    }
    return 0;
}

/* ---- the active set (StageLQP.solve) ------------------------------------------------------ */
static void hist_reset(void)
{
    nhist = 0;
    hpos = 0;
}

static void hist_push(signed char (*w)[NW])
{
    memcpy(hist[hpos], w, sizeof hist[0]);
    hpos = (hpos + 1) % MPC_LQP_HISTORY;
    nhist += nhist < MPC_LQP_HISTORY;
}

static int hist_has(signed char (*w)[NW])
{
    int i;
    for (i = 0; i < nhist; ++i) {
        if (memcmp(hist[i], w, sizeof hist[0]) == 0) {
            return 1;
        }
    }
    return 0;
}

/* x0, offsets e and the tension bounds from OSQP's lb, ub (MPC._stage_data); 0, or
 * MPC_LQP_BAD_INPUT for what StageLQP.solve rejects (not finite x0 / e, NaN bound, lt = +inf,
 * ut = -inf, lt > ut) */
static int stage_data(const double *lb, const double *ub)
{
    const double dt = mpc_step_dt;
    const int r0 = NX + NX * H;
    int k, i;
    for (i = 0; i < r0; ++i) {
        if (!isfinite(lb[i])) {
            return MPC_LQP_BAD_INPUT;
        }
    }
    for (i = 0; i < NX; ++i) {
        x0v[i] = lb[i];
    }
    for (k = 0; k < H; ++k) {
        const double *eq = lb + NX + NX * k;
        for (i = 0; i < 6; ++i) {
            ev[k][i] = dt * eq[i] + eq[6 + i];
            ev[k][6 + i] = eq[i];
        }
        for (i = 0; i < NW; ++i) {
            double l = lb[r0 + NW * k + i], u = ub[r0 + NW * k + i];
            if (isnan(l) || isnan(u) || l == INFINITY || u == -INFINITY || l > u) {
                return MPC_LQP_BAD_INPUT;
            }
            lt[k][i] = l;
            ut[k][i] = u;
        }
    }
    return 0;
}

/* the start: the previous working set shifted by one stage (the last kept), or all free;
 * equal bounds fixed, an input fixed at an infinite bound freed */
static void warm_start(void)
{
    int k, i;
    for (k = 0; k < H; ++k) {
        int src = k < H - 1 ? k + 1 : H - 1;
        for (i = 0; i < NW; ++i) {
            nws[k][i] = have_ws ? ws[src][i] : FREE;
        }
    }
    for (k = 0; k < H; ++k) {
        for (i = 0; i < NW; ++i) {
            signed char w = lt[k][i] == ut[k][i] ? LOWER : nws[k][i];
            if ((w == LOWER && lt[k][i] == -INFINITY) || (w == UPPER && ut[k][i] == INFINITY)) {
                w = FREE;
            }
            ws[k][i] = w;
        }
    }
}

/* after a pass: -2 if a v is not finite; else nws = the primal-dual rule's set and the first
 * input (k NW + i) whose KKT condition fails by more than tol = KKT_TOL (1 + max |v|), -1 for
 * none (StageLQP.solve's _violations) */
static int kkt_and_rule(void)
{
    double vmax = 0.0, tol;
    int k, i, first = -1, finite = 1;
    for (k = 0; k < H; ++k) {
        for (i = 0; i < NW; ++i) {
            double a = fabs(vs[k][i]);
            finite &= isfinite(vs[k][i]) != 0;
            vmax = a > vmax ? a : vmax;
        }
    }
    if (!finite) {
        return -2;
    }
    tol = MPC_LQP_KKT_TOL * (1.0 + vmax);
    for (k = 0; k < H; ++k) {
        const double *Hu = Huup[k];
        for (i = 0; i < NW; ++i) {
            const double v = vs[k][i], g = gs[k][i], hu = Hu[i * NW + i];
            const double z = v - g / hu;
            const int eq = lt[k][i] == ut[k][i];
            int bad;
            signed char w = z < lt[k][i] ? LOWER : (z > ut[k][i] ? UPPER : FREE);
            if (ws[k][i] == FREE) {
                bad = v < lt[k][i] - tol || v > ut[k][i] + tol;
            } else if (ws[k][i] == LOWER) {
                bad = !eq && g < -tol * hu;
            } else {
                bad = g > tol * hu;
            }
            if (bad && first < 0) {
                first = k * NW + i;
            }
            nws[k][i] = eq ? LOWER : w;
        }
    }
    return first;
}

int mpc_lqp_solve(const double *lb, const double *ub, int max_iter, double du0[NW],
                  int *iterations)
{
    int i, it = 0, converged = 0, pivot = 0;
    double cx[NW], dv0[NW];
    *iterations = 0;
    if (!ready) {
        return MPC_LQP_NO_STAGES;
    }
    if (max_iter < 1 || stage_data(lb, ub) != 0) {
        return MPC_LQP_BAD_INPUT;
    }
    warm_start();
    hist_reset();
    hist_push(ws);
    while (it < max_iter) {
        int first, rc = riccati_pass();
        if (rc != 0) {
            return rc;
        }
        ++it;
        first = kkt_and_rule();
        if (first < 0) {
            converged = first == -1;
            break;
        }
        if (!pivot && (hist_has(nws) || it >= MPC_LQP_PDAS_PASSES)) {
            /* a cycle (or too long): single pivots from here */
            pivot = 1;
            hist_reset();
            hist_push(ws);
        }
        if (pivot) { /* only the first violated input takes the rule's value */
            signed char w = nws[first / NW][first % NW];
            memcpy(nws, ws, sizeof ws);
            nws[first / NW][first % NW] = w;
        }
        memcpy(ws, nws, sizeof ws);
        if (pivot && hist_has(ws)) {
            break; /* single pivots repeat a set: give up (rounding) */
        }
        hist_push(ws);
    }
    have_ws = 1;
    *iterations = it;
    /* du_0 = G_0 (v_0 - C_0 x_0) */
    mv(Cm[0], xs[0], cx, NW, NX, 0);
    for (i = 0; i < NW; ++i) {
        dv0[i] = vs[0][i] - cx[i];
    }
    mv(Gm[0], dv0, du0, NW, NW, 0);
    return converged;
}
