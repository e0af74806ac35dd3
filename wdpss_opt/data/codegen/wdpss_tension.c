/* Exact tension distribution for a rig with redundancy 2 (n = 8 wires, 6 DOF).
 *
 * Problem (all sizes fixed at compile time, no memory allocated):
 *
 *     minimise   1/2 (t - t_ref)^T diag(W) (t - t_ref)
 *     subject to M t = b,   t_min <= t <= t_max        (M is 6 x n, rank 6)
 *
 * Method. With s = sqrt(W) (t - t_ref) the objective is 1/2 |s|^2 and the equality reads
 * K^T s = b - M t_ref with K = (M diag(W)^-1/2)^T (n x 6). A Householder QR K = Q R splits
 * s = Q1 y + Q2 lambda: y is fixed by R^T y = b - M t_ref, and lambda (2 numbers) spans the null
 * space. Since |s|^2 = |y|^2 + |lambda|^2, the problem is: the point of the convex polygon
 * { lambda : lo <= s0 + Q2 lambda <= hi } nearest to the origin. It is the origin when that is
 * feasible; otherwise it lies on an edge, i.e. on one of the 2n lines where a bound is active,
 * at the point of that line's feasible interval nearest to the origin's projection. Checking the
 * origin and the 2n lines (each against the other n - 1 wires) is exact and costs O(n^2) flops;
 * the lines are visited by increasing distance to the origin, so the search stops at the first
 * line that cannot beat the best point found (usually after one or two lines). No candidate at
 * all proves the polygon empty: the pose is infeasible. No iteration, no allocation.
 *
 * This file is copied verbatim by wdpss_opt.codegen; the geometry lives in wdpss.h.
 */
#include <math.h>
#include <stddef.h>

#include "wdpss.h"

#define NW WDPSS_N_WIRES
#define NC 6

#if NW != NC + 2
#error "wdpss_tension.c solves redundancy 2 only (8 wires for 6 DOF)"
#endif

static int finite_all(const double *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

/* Householder QR of K (NW x NC, column-major, overwritten by the reflectors v_k stored in
 * K[k.., k]). rdiag receives the diagonal of R, beta the reflector scales
 * (H_k = I - beta_k v_k v_k^T). Returns 0 if a column is exactly zero. */
static int householder_qr(double K[NW * NC], double rdiag[NC], double beta[NC])
{
    int k, i, c;
    for (k = 0; k < NC; ++k) {
        double *col = K + k * NW;
        double sigma = 0.0, alpha, x0;
        for (i = k; i < NW; ++i) {
            sigma += col[i] * col[i];
        }
        sigma = sqrt(sigma);
        if (sigma == 0.0) {
            return 0;
        }
        x0 = col[k];
        alpha = x0 >= 0.0 ? -sigma : sigma;
        col[k] = x0 - alpha;
        beta[k] = 1.0 / (sigma * (sigma + fabs(x0)));
        rdiag[k] = alpha;
        for (c = k + 1; c < NC; ++c) {
            double *other = K + c * NW;
            double s = 0.0;
            for (i = k; i < NW; ++i) {
                s += col[i] * other[i];
            }
            s *= beta[k];
            for (i = k; i < NW; ++i) {
                other[i] -= s * col[i];
            }
        }
    }
    return 1;
}

/* z <- Q z = H_0 H_1 ... H_5 z. */
static void apply_q(const double K[NW * NC], const double beta[NC], double z[NW])
{
    int k, i;
    for (k = NC - 1; k >= 0; --k) {
        const double *v = K + k * NW;
        double s = 0.0;
        for (i = k; i < NW; ++i) {
            s += v[i] * z[i];
        }
        s *= beta[k];
        for (i = k; i < NW; ++i) {
            z[i] -= s * v[i];
        }
    }
}

static void set_info(wdpss_qp_info *info, int status, int wire)
{
    if (info != NULL) {
        info->status = status;
        info->wire = wire;
    }
}

static void zero(double *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        x[i] = 0.0;
    }
}

/* Is value v within [lo - tol, hi + tol]? (infinite bounds allowed) */
static int inside(double v, double lo, double hi, double tol)
{
    return v >= lo - tol && v <= hi + tol;
}

/* The point nearest to the origin on the line {lambda : s0_j + N_j lambda = c} within the
 * polygon. Feasible interval of sigma along the line: exact [slo, shi] for the answer, and
 * widened by the tolerance to decide whether it is empty. Returns 0 if it is empty. */
static int line_candidate(int j, double c, const double s0[NW], const double N0[NW],
                          const double N1[NW], const double lo[NW], const double hi[NW],
                          const double tol[NW], double lam[2])
{
    double n0 = N0[j], n1 = N1[j], nn = n0 * n0 + n1 * n1, nrm = sqrt(nn);
    double l0[2], d[2], sig;
    double slo = -INFINITY, shi = INFINITY, slo_w = -INFINITY, shi_w = INFINITY;
    int k;
    l0[0] = n0 * (c - s0[j]) / nn;
    l0[1] = n1 * (c - s0[j]) / nn;
    d[0] = -n1 / nrm;
    d[1] = n0 / nrm;
    for (k = 0; k < NW && slo_w <= shi_w; ++k) {
        double base, slope, inv, a, bb, wid;
        if (k == j) {
            continue;
        }
        base = s0[k] + N0[k] * l0[0] + N1[k] * l0[1];
        slope = N0[k] * d[0] + N1[k] * d[1];
        if (fabs(slope) < 1e-14) {
            if (!inside(base, lo[k], hi[k], tol[k])) {
                return 0;
            }
            continue;
        }
        inv = 1.0 / slope;
        a = (lo[k] - base) * inv;
        bb = (hi[k] - base) * inv;
        wid = tol[k] * fabs(inv);
        if (a > bb) {
            double tmp = a;
            a = bb;
            bb = tmp;
        }
        slo = fmax(slo, a);
        shi = fmin(shi, bb);
        slo_w = fmax(slo_w, a - wid);
        shi_w = fmin(shi_w, bb + wid);
    }
    if (!(slo_w <= shi_w)) {
        return 0;
    }
    if (slo <= shi) {
        sig = slo > 0.0 ? slo : (shi < 0.0 ? shi : 0.0);
    } else { /* empty only by rounding: a single point */
        sig = 0.5 * (slo + shi);
    }
    lam[0] = l0[0] + sig * d[0];
    lam[1] = l0[1] + sig * d[1];
    return 1;
}

int wdpss_box_qp(const double M[NC * NW], const double b[NC], const double t_min[NW],
                 const double t_max[NW], const double t_ref_in[NW], const double W_in[NW],
                 double t[NW], wdpss_qp_info *info)
{
    double K[NW * NC], rdiag[NC], beta[NC], y[NC], s0[NW], nsp[2][NW];
    double sw[NW], lo[NW], hi[NW], tol[NW], t_ref[NW], rhs[NC];
    double best[2] = {0.0, 0.0}, best_val = INFINITY, rmax = 0.0;
    int i, j, k, side, found = 0;

    zero(t, NW);
    set_info(info, WDPSS_BAD_INPUT, -1);
    if (!finite_all(M, NC * NW) || !finite_all(b, NC)) {
        return WDPSS_BAD_INPUT;
    }
    for (j = 0; j < NW; ++j) {
        double w = W_in != NULL ? W_in[j] : 1.0;
        if (isnan(t_min[j]) || isnan(t_max[j]) || !(t_min[j] < t_max[j]) || !isfinite(w)
            || !(w > 0.0)) {
            set_info(info, WDPSS_BAD_INPUT, j);
            return WDPSS_BAD_INPUT;
        }
        t_ref[j] = t_ref_in != NULL ? t_ref_in[j] : 0.5 * (t_min[j] + t_max[j]);
        if (!isfinite(t_ref[j])) {
            set_info(info, WDPSS_BAD_INPUT, j);
            return WDPSS_BAD_INPUT;
        }
        sw[j] = sqrt(w);
        lo[j] = sw[j] * (t_min[j] - t_ref[j]);
        hi[j] = sw[j] * (t_max[j] - t_ref[j]);
        tol[j] = WDPSS_TENSION_TOL * sw[j]
                 * (1.0 + fmax(isfinite(t_min[j]) ? fabs(t_min[j]) : 0.0,
                               isfinite(t_max[j]) ? fabs(t_max[j]) : 0.0));
    }

    /* K = (M diag(W)^-1/2)^T, rhs = b - M t_ref. */
    for (i = 0; i < NC; ++i) {
        rhs[i] = b[i];
        for (j = 0; j < NW; ++j) {
            K[j + NW * i] = M[i + NC * j] / sw[j];
            rhs[i] -= M[i + NC * j] * t_ref[j];
        }
    }
    if (!householder_qr(K, rdiag, beta)) {
        set_info(info, WDPSS_SINGULAR, -1);
        return WDPSS_SINGULAR;
    }
    for (i = 0; i < NC; ++i) {
        rmax = fmax(rmax, fabs(rdiag[i]));
    }
    for (i = 0; i < NC; ++i) {
        if (fabs(rdiag[i]) <= WDPSS_RANK_TOL * rmax) {
            set_info(info, WDPSS_SINGULAR, -1);
            return WDPSS_SINGULAR;
        }
    }
    /* R^T y = rhs (R upper triangular: R[i][c] = K[i + NW c] for i < c). */
    for (i = 0; i < NC; ++i) {
        double acc = rhs[i];
        for (k = 0; k < i; ++k) {
            acc -= K[k + NW * i] * y[k];
        }
        y[i] = acc / rdiag[i];
    }
    zero(s0, NW);
    for (i = 0; i < NC; ++i) {
        s0[i] = y[i];
    }
    apply_q(K, beta, s0);
    for (k = 0; k < 2; ++k) {
        zero(nsp[k], NW);
        nsp[k][NC + k] = 1.0;
        apply_q(K, beta, nsp[k]);
    }

    /* Wires the null space cannot move: their tension is fixed by the wrench. */
    for (j = 0; j < NW; ++j) {
        double nn = nsp[0][j] * nsp[0][j] + nsp[1][j] * nsp[1][j];
        if (nn < 1e-24 && !inside(s0[j], lo[j], hi[j], tol[j])) {
            set_info(info, WDPSS_INFEASIBLE, j);
            return WDPSS_INFEASIBLE;
        }
    }

    /* Candidate 1: the unconstrained optimum lambda = 0 (feasible without tolerance). */
    for (j = 0; j < NW && inside(s0[j], lo[j], hi[j], 0.0); ++j) {
    }
    if (j == NW) {
        found = 1;
        best_val = 0.0;
    }
    /* Candidates 2..: the nearest feasible point on each line where one bound is active, the
     * lines visited by increasing distance to the origin, which bounds the value of any point
     * on them from below: the first line at or beyond the best value found ends the search. */
    if (!found) {
        double dist[2 * NW];
        int order[2 * NW], m = 0, q;
        for (j = 0; j < NW; ++j) {
            double nn = nsp[0][j] * nsp[0][j] + nsp[1][j] * nsp[1][j];
            for (side = 0; side < 2 && nn >= 1e-24; ++side) {
                double c = side == 0 ? lo[j] : hi[j];
                if (isfinite(c)) {
                    double dj = (c - s0[j]) * (c - s0[j]) / nn;
                    for (q = m; q > 0 && dist[q - 1] > dj; --q) { /* insertion sort */
                        dist[q] = dist[q - 1];
                        order[q] = order[q - 1];
                    }
                    dist[q] = dj;
                    order[q] = 2 * j + side;
                    ++m;
                }
            }
        }
        for (q = 0; q < m && !(found && dist[q] >= best_val); ++q) {
            double lam[2], val;
            j = order[q] / 2;
            double c = order[q] % 2 == 0 ? lo[j] : hi[j];
            if (line_candidate(j, c, s0, nsp[0], nsp[1], lo, hi, tol, lam)) {
                val = lam[0] * lam[0] + lam[1] * lam[1];
                if (!found || val < best_val) {
                    found = 1;
                    best_val = val;
                    best[0] = lam[0];
                    best[1] = lam[1];
                }
            }
        }
    }
    if (!found) {
        set_info(info, WDPSS_INFEASIBLE, -1);
        return WDPSS_INFEASIBLE;
    }

    for (j = 0; j < NW; ++j) {
        double s = s0[j] + nsp[0][j] * best[0] + nsp[1][j] * best[1];
        t[j] = t_ref[j] + s / sw[j];
        /* A bound met to rounding (within WDPSS_TENSION_TOL) is met exactly. */
        if (t[j] < t_min[j]) {
            t[j] = t_min[j];
        } else if (t[j] > t_max[j]) {
            t[j] = t_max[j];
        }
    }
    if (info != NULL) {
        double res = 0.0, margin = INFINITY, obj = 0.0;
        for (i = 0; i < NC; ++i) {
            double acc = -b[i];
            for (j = 0; j < NW; ++j) {
                acc += M[i + NC * j] * t[j];
            }
            res = fmax(res, fabs(acc));
        }
        for (j = 0; j < NW; ++j) {
            double dj = t[j] - t_ref[j], wj = sw[j] * sw[j];
            margin = fmin(margin, fmin(t[j] - t_min[j], t_max[j] - t[j]));
            obj += 0.5 * wj * dj * dj;
        }
        info->residual = res;
        info->margin = margin;
        info->objective = obj;
    }
    set_info(info, WDPSS_OK, -1);
    return WDPSS_OK;
}
