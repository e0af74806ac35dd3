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
 * wdpss_pinv_box (the PD step's solver) is the same problem with M = J^T, t_ref = the
 * minimum-norm solution x0 = J (J^T J)^-1 b and W = I: there y = 0, and one QR of J gives both
 * x0 = Q1 R^-T b and the null space Q2.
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

/* Loops over the NW wires or NC coordinates: gcc (8+) unrolls them whole, which halves the
 * instructions of the factorisation (no effect on the results). */
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 8
#define UNROLL _Pragma("GCC unroll 8")
#else
#define UNROLL
#endif

/* max / min with the NaN rule of C99 fmax / fmin for a NaN second operand (it is ignored), as
 * inline code: gcc does not inline fmax / fmin in C99 mode. */
static double max_d(double a, double b) { return b > a ? b : a; }
static double min_d(double a, double b) { return b < a ? b : a; }

/* Are all x[i] finite? x * 0 is 0 for a finite x, NaN for an infinite or NaN one. */
static int finite_all(const double *x, int n)
{
    double acc = 0.0;
    int i;
    for (i = 0; i < n; ++i) {
        acc += x[i] * 0.0;
    }
    return acc == 0.0;
}

/* Householder QR of K (NW x NC, column-major, overwritten by the reflectors v_k stored in
 * K[k.., k] and R strictly above the diagonal). rdiag receives the diagonal of R, beta the
 * reflector scales (H_k = I - beta_k v_k v_k^T). Returns WDPSS_SINGULAR if a pivot is below
 * WDPSS_RANK_TOL times the largest one (or a column is exactly zero), else WDPSS_OK. */
static int householder_qr(double K[NW * NC], double rdiag[NC], double beta[NC])
{
    double rmax = 0.0;
    int k, i, c;
    UNROLL
    for (k = 0; k < NC; ++k) {
        double *col = K + k * NW;
        double sigma = 0.0, alpha, x0, bk;
        UNROLL
        for (i = k; i < NW; ++i) {
            sigma += col[i] * col[i];
        }
        sigma = sqrt(sigma);
        if (sigma == 0.0) {
            return WDPSS_SINGULAR;
        }
        x0 = col[k];
        alpha = x0 >= 0.0 ? -sigma : sigma;
        col[k] = x0 - alpha;
        bk = 1.0 / (sigma * (sigma + fabs(x0)));
        beta[k] = bk;
        rdiag[k] = alpha;
        rmax = max_d(rmax, sigma);
        UNROLL
        for (c = k + 1; c < NC; ++c) {
            double *other = K + c * NW;
            double s = 0.0;
            UNROLL
            for (i = k; i < NW; ++i) {
                s += col[i] * other[i];
            }
            s *= bk;
            UNROLL
            for (i = k; i < NW; ++i) {
                other[i] -= s * col[i];
            }
        }
    }
    UNROLL
    for (k = 0; k < NC; ++k) {
        if (fabs(rdiag[k]) <= WDPSS_RANK_TOL * rmax) {
            return WDPSS_SINGULAR;
        }
    }
    return WDPSS_OK;
}

/* z <- Q [y; 0] for R^T y = rhs (R upper triangular: R[i][c] = K[i + NW c] for i < c): the
 * minimum-norm solution of K^T z = rhs. */
static void min_norm_solution(const double K[NW * NC], const double rdiag[NC],
                              const double beta[NC], const double rhs[NC], double z[NW])
{
    int i, k;
    UNROLL
    for (i = 0; i < NC; ++i) {
        double acc = rhs[i];
        UNROLL
        for (k = 0; k < i; ++k) {
            acc -= K[k + NW * i] * z[k];
        }
        z[i] = acc / rdiag[i];
    }
    z[NC] = 0.0;
    z[NC + 1] = 0.0;
    /* z <- H_0 H_1 ... H_5 z */
    UNROLL
    for (k = NC - 1; k >= 0; --k) {
        const double *v = K + k * NW;
        double s = 0.0;
        UNROLL
        for (i = k; i < NW; ++i) {
            s += v[i] * z[i];
        }
        s *= beta[k];
        UNROLL
        for (i = k; i < NW; ++i) {
            z[i] -= s * v[i];
        }
    }
}

/* The null-space basis Q2 = Q [0; I_2] (orthonormal columns n0, n1). */
static void null_space(const double K[NW * NC], const double beta[NC], double n0[NW],
                       double n1[NW])
{
    int i, k;
    UNROLL
    for (i = 0; i < NW; ++i) {
        n0[i] = 0.0;
        n1[i] = 0.0;
    }
    n0[NC] = 1.0;
    n1[NC + 1] = 1.0;
    UNROLL
    for (k = NC - 1; k >= 0; --k) { /* both columns <- H_k (...) */
        const double *v = K + k * NW;
        double s0 = 0.0, s1 = 0.0;
        UNROLL
        for (i = k; i < NW; ++i) {
            s0 += v[i] * n0[i];
            s1 += v[i] * n1[i];
        }
        s0 *= beta[k];
        s1 *= beta[k];
        UNROLL
        for (i = k; i < NW; ++i) {
            n0[i] -= s0 * v[i];
            n1[i] -= s1 * v[i];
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

/* Is lam = alpha N_j + beta N_r with the signs of the KKT conditions of min 1/2 |lam|^2 (the
 * multiplier of an active lower bound >= 0, of an active upper bound <= 0)? Then lam, a
 * feasible point where bound (j, j_upper) and bound (r, r_upper) are active, is the optimum. */
static int kkt_vertex(const double lam[2], int j, int j_upper, int r, int r_upper,
                      const double N0[NW], const double N1[NW])
{
    double det = N0[j] * N1[r] - N1[j] * N0[r], alpha, beta;
    if (!(fabs(det) > 1e-12 * (N0[j] * N0[j] + N1[j] * N1[j] + N0[r] * N0[r] + N1[r] * N1[r]))) {
        return 0;
    }
    alpha = (lam[0] * N1[r] - lam[1] * N0[r]) / det;
    beta = (N0[j] * lam[1] - N1[j] * lam[0]) / det;
    return (j_upper ? alpha <= 0.0 : alpha >= 0.0) && (r_upper ? beta <= 0.0 : beta >= 0.0);
}

/* The point nearest to the origin on the line {lambda : s0_j + N_j lambda = c} (c = lo_j, or
 * hi_j when upper) within the polygon. Feasible interval of sigma along the line: exact
 * [slo, shi] for the answer, and widened by the tolerance to decide whether it is empty.
 * Returns 0 if it is empty, else 1, or 2 when the KKT conditions prove the point the optimum
 * of the whole polygon (the bound of the line violated at the origin, see polygon_nearest). */
static int line_candidate(int j, int upper, const double s0[NW], const double N0[NW],
                          const double N1[NW], const double lo[NW], const double hi[NW],
                          const double tol[NW], double lam[2])
{
    double n0 = N0[j], n1 = N1[j], nn = n0 * n0 + n1 * n1, nrm = sqrt(nn);
    double c = upper ? hi[j] : lo[j], l0[2], d[2], sig;
    double slo = -INFINITY, shi = INFINITY, slo_w = -INFINITY, shi_w = INFINITY;
    int k, k_lo = -1, k_hi = -1, up_lo = 0, up_hi = 0;
    l0[0] = n0 * (c - s0[j]) / nn;
    l0[1] = n1 * (c - s0[j]) / nn;
    d[0] = -n1 / nrm;
    d[1] = n0 / nrm;
    UNROLL
    for (k = 0; k < NW; ++k) {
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
        wid = tol[k] * fabs(inv);
        if (slope > 0.0) { /* sigma in [(lo - base) / slope, (hi - base) / slope] */
            a = (lo[k] - base) * inv;
            bb = (hi[k] - base) * inv;
        } else {
            a = (hi[k] - base) * inv;
            bb = (lo[k] - base) * inv;
        }
        if (a > slo) {
            slo = a;
            k_lo = k;
            up_lo = slope < 0.0;
        }
        if (bb < shi) {
            shi = bb;
            k_hi = k;
            up_hi = slope > 0.0;
        }
        slo_w = max_d(slo_w, a - wid);
        shi_w = min_d(shi_w, bb + wid);
    }
    if (!(slo_w <= shi_w)) {
        return 0;
    }
    if (!(slo <= shi)) { /* empty only by rounding: a single point */
        sig = 0.5 * (slo + shi);
        lam[0] = l0[0] + sig * d[0];
        lam[1] = l0[1] + sig * d[1];
        return 1;
    }
    sig = slo > 0.0 ? slo : (shi < 0.0 ? shi : 0.0);
    lam[0] = l0[0] + sig * d[0];
    lam[1] = l0[1] + sig * d[1];
    if (sig == 0.0) { /* the projection of the origin: one active bound, multiplier > 0 */
        return 2;
    }
    return kkt_vertex(lam, j, upper, sig == slo ? k_lo : k_hi, sig == slo ? up_lo : up_hi, N0, N1)
               ? 2
               : 1;
}

/* The point lambda of the polygon {lo <= s0 + N0 lambda_0 + N1 lambda_1 <= hi} (N orthonormal)
 * nearest to the origin, exactly (see the top of this file). Returns WDPSS_OK, or
 * WDPSS_INFEASIBLE with *wire the wire whose tension the null space cannot move (or -1).
 * Only the lines of bounds the origin violates are searched: at the nearest point p (if not
 * the origin) p = sum mu_i g_i over the active bounds g_i . lambda >= h_i, mu_i >= 0, so
 * 0 < |p|^2 = sum mu_i h_i and some active bound has h_i > 0, i.e. is violated at the origin;
 * p, lying on that bound's line, is that line's nearest feasible point. The lines are visited
 * farthest first (every line's distance is a lower bound of |p|^2, so the farthest line's
 * projection, if feasible, is p); the search ends at a point the KKT conditions prove optimal,
 * else it takes the best point of all the lines. */
static int polygon_nearest(const double s0[NW], const double N0[NW], const double N1[NW],
                           const double lo[NW], const double hi[NW], const double tol[NW],
                           double best[2], int *wire)
{
    double dist[NW], best_val = INFINITY;
    int line[NW], m = 0, q, j, found = 0;

    best[0] = 0.0;
    best[1] = 0.0;
    *wire = -1;
    UNROLL
    for (j = 0; j < NW; ++j) {
        double nn = N0[j] * N0[j] + N1[j] * N1[j], c, dj;
        int code;
        if (nn < 1e-24) { /* the null space cannot move this wire: its tension is fixed */
            if (!inside(s0[j], lo[j], hi[j], tol[j])) {
                *wire = j;
                return WDPSS_INFEASIBLE;
            }
            continue;
        }
        if (s0[j] < lo[j]) {
            c = lo[j];
            code = 2 * j;
        } else if (s0[j] > hi[j]) {
            c = hi[j];
            code = 2 * j + 1;
        } else {
            continue;
        }
        /* a violated (so finite) bound: its line, by decreasing distance (insertion sort) */
        dj = (c - s0[j]) * (c - s0[j]) / nn;
        for (q = m; q > 0 && dist[q - 1] < dj; --q) {
            dist[q] = dist[q - 1];
            line[q] = line[q - 1];
        }
        dist[q] = dj;
        line[q] = code;
        ++m;
    }
    if (m == 0) { /* the origin is feasible: the unconstrained optimum */
        return WDPSS_OK;
    }
    for (q = 0; q < m; ++q) {
        double lam[2], val;
        int got = line_candidate(line[q] / 2, line[q] % 2, s0, N0, N1, lo, hi, tol, lam);
        if (got) {
            val = lam[0] * lam[0] + lam[1] * lam[1];
            if (!found || val < best_val) {
                found = 1;
                best_val = val;
                best[0] = lam[0];
                best[1] = lam[1];
            }
            if (got == 2) {
                break;
            }
        }
    }
    return found ? WDPSS_OK : WDPSS_INFEASIBLE;
}

/* Feasibility tolerance of a bound pair (see WDPSS_TENSION_TOL) in s = sqrt(W) t. */
static double bound_tol(double sw, double t_min, double t_max)
{
    double m = max_d(isfinite(t_min) ? fabs(t_min) : 0.0, isfinite(t_max) ? fabs(t_max) : 0.0);
    return WDPSS_TENSION_TOL * sw * (1.0 + m);
}

/* info->residual, margin, objective of t for M t = b (M 6 x n or, transposed, K = M^T). */
static void fill_info(wdpss_qp_info *info, const double *M, int transposed, const double b[NC],
                      const double t_min[NW], const double t_max[NW], const double t_ref[NW],
                      const double sw[NW], const double t[NW])
{
    double res = 0.0, margin = INFINITY, obj = 0.0;
    int i, j;
    UNROLL
    for (i = 0; i < NC; ++i) {
        double acc = -b[i];
        UNROLL
        for (j = 0; j < NW; ++j) {
            acc += (transposed ? M[j + NW * i] : M[i + NC * j]) * t[j];
        }
        res = max_d(res, fabs(acc));
    }
    UNROLL
    for (j = 0; j < NW; ++j) {
        double dj = t[j] - t_ref[j], wj = sw != NULL ? sw[j] * sw[j] : 1.0;
        margin = min_d(margin, min_d(t[j] - t_min[j], t_max[j] - t[j]));
        obj += 0.5 * wj * dj * dj;
    }
    info->residual = res;
    info->margin = margin;
    info->objective = obj;
}

/* t_ref + s / sw clamped to the limits: a bound met to rounding (within WDPSS_TENSION_TOL) is
 * met exactly. */
static void finish(const double t_ref[NW], const double s0[NW], const double N0[NW],
                   const double N1[NW], const double best[2], const double sw[NW],
                   const double t_min[NW], const double t_max[NW], double t[NW])
{
    int j;
    UNROLL
    for (j = 0; j < NW; ++j) {
        double s = s0[j] + N0[j] * best[0] + N1[j] * best[1];
        double tj = t_ref[j] + (sw != NULL ? s / sw[j] : s);
        t[j] = tj < t_min[j] ? t_min[j] : (tj > t_max[j] ? t_max[j] : tj);
    }
}

int wdpss_box_qp(const double M[NC * NW], const double b[NC], const double t_min[NW],
                 const double t_max[NW], const double t_ref_in[NW], const double W_in[NW],
                 double t[NW], wdpss_qp_info *info)
{
    double K[NW * NC], rdiag[NC], beta[NC], s0[NW], nsp[2][NW];
    double sw[NW], lo[NW], hi[NW], tol[NW], t_ref[NW], rhs[NC], best[2];
    int i, j, rc, wire;

    zero(t, NW);
    set_info(info, WDPSS_BAD_INPUT, -1);
    if (!finite_all(M, NC * NW) || !finite_all(b, NC)) {
        return WDPSS_BAD_INPUT;
    }
    UNROLL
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
        tol[j] = bound_tol(sw[j], t_min[j], t_max[j]);
    }

    /* K = (M diag(W)^-1/2)^T, rhs = b - M t_ref. */
    UNROLL
    for (i = 0; i < NC; ++i) {
        rhs[i] = b[i];
        UNROLL
        for (j = 0; j < NW; ++j) {
            K[j + NW * i] = M[i + NC * j] / sw[j];
            rhs[i] -= M[i + NC * j] * t_ref[j];
        }
    }
    if (householder_qr(K, rdiag, beta) != WDPSS_OK) {
        set_info(info, WDPSS_SINGULAR, -1);
        return WDPSS_SINGULAR;
    }
    min_norm_solution(K, rdiag, beta, rhs, s0);
    null_space(K, beta, nsp[0], nsp[1]);
    rc = polygon_nearest(s0, nsp[0], nsp[1], lo, hi, tol, best, &wire);
    if (rc != WDPSS_OK) {
        set_info(info, rc, wire);
        return rc;
    }
    finish(t_ref, s0, nsp[0], nsp[1], best, sw, t_min, t_max, t);
    if (info != NULL) {
        fill_info(info, M, 0, b, t_min, t_max, t_ref, sw, t);
    }
    set_info(info, WDPSS_OK, -1);
    return WDPSS_OK;
}

/* Which input of wdpss_pinv_box is not finite: WDPSS_BAD_INPUT, else `otherwise`. */
static int pinv_box_failure(const double J[NW * NC], const double b[NC], const double d[NW],
                            int otherwise)
{
    return finite_all(J, NW * NC) && finite_all(b, NC) && finite_all(d, NW) ? otherwise
                                                                             : WDPSS_BAD_INPUT;
}

int wdpss_pinv_box(const double J[NW * NC], const double b[NC], const double d[NW],
                   const double t_min[NW], const double t_max[NW], double x[NW], double x0[NW],
                   double xd[NW], wdpss_qp_info *info)
{
    double K[NW * NC], rdiag[NC], beta[NC], nsp[2][NW], s0[NW];
    double lo_x[NW], hi_x[NW], lo[NW], hi[NW], tol[NW], best[2];
    int i, j, rc, wire;

    set_info(info, WDPSS_BAD_INPUT, -1);
    UNROLL
    for (j = 0; j < NW; ++j) {
        if (isnan(t_min[j]) || isnan(t_max[j]) || !(t_min[j] < t_max[j])) {
            set_info(info, WDPSS_BAD_INPUT, j);
            return WDPSS_BAD_INPUT;
        }
    }
    for (i = 0; i < NW * NC; ++i) {
        K[i] = J[i];
    }
    if (householder_qr(K, rdiag, beta) != WDPSS_OK) {
        rc = pinv_box_failure(J, b, d, WDPSS_SINGULAR);
        set_info(info, rc, -1);
        return rc;
    }
    min_norm_solution(K, rdiag, beta, b, x0);
    UNROLL
    for (j = 0; j < NW; ++j) {
        xd[j] = x0[j] + d[j];
    }
    if (x == NULL) {
        rc = finite_all(x0, NW) && finite_all(xd, NW) ? WDPSS_OK
                                                       : pinv_box_failure(J, b, d, WDPSS_EVAL_ERROR);
        set_info(info, rc, -1);
        return rc;
    }
    /* t_min <= xd + v <= t_max  <=>  x0 + t_min - xd <= x0 + v <= x0 + t_max - xd: the
     * problem of wdpss_box_qp with M = J^T, b = J^T x0, t_ref = x0, W = I, where s0 = 0. */
    UNROLL
    for (j = 0; j < NW; ++j) {
        lo_x[j] = x0[j] + (t_min[j] - xd[j]);
        hi_x[j] = x0[j] + (t_max[j] - xd[j]);
        lo[j] = lo_x[j] - x0[j];
        hi[j] = hi_x[j] - x0[j];
        tol[j] = bound_tol(1.0, lo_x[j], hi_x[j]);
        s0[j] = 0.0;
    }
    null_space(K, beta, nsp[0], nsp[1]);
    rc = polygon_nearest(s0, nsp[0], nsp[1], lo, hi, tol, best, &wire);
    if (rc != WDPSS_OK) {
        rc = pinv_box_failure(J, b, d, rc);
        set_info(info, rc, rc == WDPSS_BAD_INPUT ? -1 : wire);
        return rc;
    }
    finish(x0, s0, nsp[0], nsp[1], best, NULL, lo_x, hi_x, x);
    if (!finite_all(x, NW) || !finite_all(x0, NW) || !finite_all(xd, NW)) {
        rc = pinv_box_failure(J, b, d, WDPSS_EVAL_ERROR);
        set_info(info, rc, -1);
        return rc;
    }
    if (info != NULL) {
        double bx[NC];
        UNROLL
        for (i = 0; i < NC; ++i) { /* J^T x0 */
            bx[i] = 0.0;
            UNROLL
            for (j = 0; j < NW; ++j) {
                bx[i] += J[j + NW * i] * x0[j];
            }
        }
        fill_info(info, J, 1, bx, lo_x, hi_x, x0, NULL, x);
    }
    set_info(info, WDPSS_OK, -1);
    return WDPSS_OK;
}
