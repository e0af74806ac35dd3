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
 * { lambda : lo - s0 <= Q2 lambda <= hi - s0 } (s0 = Q1 y) nearest to the origin. It is the
 * origin when that is feasible; otherwise it lies on an edge, i.e. on one of the 2n lines where a
 * bound is active, at the point of that line's feasible interval nearest to the origin's
 * projection. Checking the origin and the lines (each against the other n - 1 wires) is exact
 * and costs O(n^2) flops; only the lines of bounds the origin violates are visited, farthest
 * first, and the search stops at a point the KKT conditions prove optimal (usually the first
 * line; see polygon_nearest). No candidate at all proves the polygon empty: the pose is
 * infeasible. No iteration, no allocation.
 *
 * wdpss_pinv_box (the PD step's solver) is the same problem with M = J^T, t_ref = the
 * minimum-norm solution x0 = J (J^T J)^-1 b and W = I: there y = 0, and one QR of J gives both
 * x0 = Q1 R^-T b and the null space Q2.
 *
 * This file is copied verbatim by wdpss_opt.codegen; the geometry lives in wdpss.h.
 */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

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

/* Two doubles handled as one: a 2-wide SIMD vector under gcc / clang (vector extensions, any
 * target: where the CPU has no such vectors the compiler emits scalar code), else (or with
 * -DWDPSS_NO_VECTOR_EXT) a struct. The arithmetic is the same, element by element, so the
 * results do not depend on which (tests/test_codegen_pd_fast.py compares both builds). */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(WDPSS_NO_VECTOR_EXT)
typedef double pair_d __attribute__((vector_size(16)));
static pair_d pair_set(double a, double b)
{
    pair_d p = {a, b};
    return p;
}
static pair_d pair_axpy(pair_d y, double a, pair_d x) { return y + a * x; }
static pair_d pair_add(pair_d x, pair_d y) { return x + y; }
static pair_d pair_sub(pair_d x, pair_d y) { return x - y; }
static pair_d pair_scale(pair_d x, double a) { return a * x; }
static pair_d pair_mul(pair_d x, pair_d y) { return x * y; }
static pair_d pair_load(const double *x) /* unaligned */
{
    pair_d p;
    memcpy(&p, x, sizeof p);
    return p;
}
static void pair_store(double *x, pair_d p) { memcpy(x, &p, sizeof p); }
static double pair_lo(pair_d p) { return p[0]; }
static double pair_hi(pair_d p) { return p[1]; }
typedef long long pair_mask __attribute__((vector_size(16)));
/* b where mask (all ones), else a */
static pair_d pair_select(pair_mask mask, pair_d b, pair_d a)
{
    return (pair_d)((mask & (pair_mask)b) | (~mask & (pair_mask)a));
}
/* max_d / min_d element by element (a NaN b gives a) */
static pair_d pair_max(pair_d a, pair_d b) { return pair_select(b > a, b, a); }
static pair_d pair_min(pair_d a, pair_d b) { return pair_select(b < a, b, a); }
/* |x| where x is finite, else 0 */
static pair_d pair_abs_finite(pair_d x)
{
    pair_d a = (pair_d)((pair_mask)x & (pair_mask){0x7fffffffffffffffLL, 0x7fffffffffffffffLL});
    return pair_select(a <= DBL_MAX, a, pair_set(0.0, 0.0));
}
#else
typedef struct {
    double lo, hi;
} pair_d;
static pair_d pair_set(double a, double b)
{
    pair_d p;
    p.lo = a;
    p.hi = b;
    return p;
}
static pair_d pair_axpy(pair_d y, double a, pair_d x)
{
    return pair_set(y.lo + a * x.lo, y.hi + a * x.hi);
}
static pair_d pair_add(pair_d x, pair_d y) { return pair_set(x.lo + y.lo, x.hi + y.hi); }
static pair_d pair_sub(pair_d x, pair_d y) { return pair_set(x.lo - y.lo, x.hi - y.hi); }
static pair_d pair_scale(pair_d x, double a) { return pair_set(a * x.lo, a * x.hi); }
static pair_d pair_mul(pair_d x, pair_d y) { return pair_set(x.lo * y.lo, x.hi * y.hi); }
static pair_d pair_load(const double *x) { return pair_set(x[0], x[1]); }
static void pair_store(double *x, pair_d p)
{
    x[0] = p.lo;
    x[1] = p.hi;
}
static double pair_lo(pair_d p) { return p.lo; }
static double pair_hi(pair_d p) { return p.hi; }
static pair_d pair_max(pair_d a, pair_d b)
{
    return pair_set(max_d(a.lo, b.lo), max_d(a.hi, b.hi));
}
static pair_d pair_min(pair_d a, pair_d b)
{
    return pair_set(min_d(a.lo, b.lo), min_d(a.hi, b.hi));
}
static double abs_finite(double x) { return fabs(x) <= DBL_MAX ? fabs(x) : 0.0; }
static pair_d pair_abs_finite(pair_d x) { return pair_set(abs_finite(x.lo), abs_finite(x.hi)); }
#endif

/* Are a[i], b[i], c[i] (NW each, NW even) all finite? As finite_all, in pairs. */
static int finite_pairs(const double *a, const double *b, const double *c)
{
    pair_d acc = pair_set(0.0, 0.0);
    int i;
    UNROLL
    for (i = 0; i < NW; i += 2) {
        acc = pair_axpy(acc, 0.0, pair_load(a + i));
        acc = pair_axpy(acc, 0.0, pair_load(b + i));
        acc = pair_axpy(acc, 0.0, pair_load(c + i));
    }
    return pair_lo(acc) + pair_hi(acc) == 0.0;
}

/* sum_{i = k}^{NW - 1} a[i] b[i] (NW even): rows (i, i + 1) in pairs from the first even i,
 * a first odd row alone; the order of the sums is fixed, the same on every compiler. */
static inline double dot_from(const double *a, const double *b, int k)
{
    pair_d acc = pair_set(0.0, 0.0);
    double first = 0.0;
    int i = k;
    if (k % 2 != 0) {
        first = a[k] * b[k];
        i = k + 1;
    }
    UNROLL
    for (; i < NW; i += 2) {
        acc = pair_axpy(acc, 1.0, pair_mul(pair_load(a + i), pair_load(b + i)));
    }
    return first + (pair_lo(acc) + pair_hi(acc));
}

/* y[i] -= s x[i] for i = k .. NW - 1 (in pairs as dot_from). */
static inline void axpy_from(double *y, double s, const double *x, int k)
{
    int i = k;
    if (k % 2 != 0) {
        y[k] -= s * x[k];
        i = k + 1;
    }
    UNROLL
    for (; i < NW; i += 2) {
        pair_store(y + i, pair_axpy(pair_load(y + i), -s, pair_load(x + i)));
    }
}


/* Householder QR of K (NW x NC, column-major, overwritten by the reflectors v_k stored in
 * K[k.., k] and R strictly above the diagonal). rdiag receives the diagonal of R, beta the
 * reflector scales (H_k = I - beta_k v_k v_k^T). Returns WDPSS_SINGULAR if a pivot is below
 * WDPSS_RANK_TOL times the largest one (or a column is exactly zero), else WDPSS_OK. */
static int householder_qr(double K[NW * NC], double rdiag[NC], double beta[NC])
{
    double rmax = 0.0;
    int k, c;
    UNROLL
    for (k = 0; k < NC; ++k) {
        double *col = K + k * NW;
        double sigma = sqrt(dot_from(col, col, k)), alpha, x0, bk;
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
            axpy_from(other, bk * dot_from(col, other, k), col, k);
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

/* z = [y; 0] for R^T y = rhs (R upper triangular: R[i][c] = K[i + NW c] for i < c). */
static void r_transpose_solve(const double K[NW * NC], const double rdiag[NC],
                              const double rhs[NC], double z[NW])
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
}

/* z <- Q [y; 0] for R^T y = rhs: the minimum-norm solution of K^T z = rhs. */
static void min_norm_solution(const double K[NW * NC], const double rdiag[NC],
                              const double beta[NC], const double rhs[NC], double z[NW])
{
    int k;
    r_transpose_solve(K, rdiag, rhs, z);
    UNROLL
    for (k = NC - 1; k >= 0; --k) { /* z <- H_0 H_1 ... H_5 z */
        const double *v = K + k * NW;
        axpy_from(z, beta[k] * dot_from(v, z, k), v, k);
    }
}

/* min_norm_solution and the null-space basis in one pass over the reflectors: z <- Q [y; 0]
 * for R^T y = rhs, and the orthonormal columns (n0, n1) = Q2 = Q [0; I_2], the three vectors
 * carried together. */
static void solution_and_null_space(const double K[NW * NC], const double rdiag[NC],
                                    const double beta[NC], const double rhs[NC], double z[NW],
                                    double n0[NW], double n1[NW])
{
    pair_d n[NW];
    int i, k;
    r_transpose_solve(K, rdiag, rhs, z);
    UNROLL
    for (i = 0; i < NC; ++i) {
        n[i] = pair_set(0.0, 0.0);
    }
    n[NC] = pair_set(1.0, 0.0);
    n[NC + 1] = pair_set(0.0, 1.0);
    UNROLL
    for (k = NC - 1; k >= 0; --k) { /* all three <- H_k (...) */
        const double *v = K + k * NW;
        pair_d sn = pair_set(0.0, 0.0);
        UNROLL
        for (i = k; i < NW; ++i) {
            sn = pair_axpy(sn, v[i], n[i]);
        }
        axpy_from(z, beta[k] * dot_from(v, z, k), v, k);
        sn = pair_scale(sn, -beta[k]);
        UNROLL
        for (i = k; i < NW; ++i) {
            n[i] = pair_axpy(n[i], v[i], sn);
        }
    }
    UNROLL
    for (i = 0; i < NW; ++i) {
        n0[i] = pair_lo(n[i]);
        n1[i] = pair_hi(n[i]);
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

/* The point nearest to the origin on the line {lambda : N_j lambda = c} (c = lo_j, or
 * hi_j when upper) within the polygon. Feasible interval of sigma along the line: exact
 * [slo, shi] for the answer, and widened by the tolerance to decide whether it is empty.
 * Returns 0 if it is empty, else 1, or 2 when the KKT conditions prove the point the optimum
 * of the whole polygon (the bound of the line violated at the origin, see polygon_nearest). */
static int line_candidate(int j, int upper, const double N0[NW], const double N1[NW],
                          const double lo[NW], const double hi[NW], const double tol[NW],
                          double lam[2])
{
    double n0 = N0[j], n1 = N1[j], nn = n0 * n0 + n1 * n1, nrm = sqrt(nn);
    double c = upper ? hi[j] : lo[j], l0[2], d[2], sig;
    double slo = -INFINITY, shi = INFINITY, slo_w = -INFINITY, shi_w = INFINITY;
    int k, k_lo = -1, k_hi = -1, up_lo = 0, up_hi = 0;
    l0[0] = n0 * c / nn;
    l0[1] = n1 * c / nn;
    d[0] = -n1 / nrm;
    d[1] = n0 / nrm;
    UNROLL
    for (k = 0; k < NW; ++k) {
        double base, slope, inv, a, bb, wid;
        if (k == j) {
            continue;
        }
        base = N0[k] * l0[0] + N1[k] * l0[1];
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

/* The point lambda of the polygon {lo <= N0 lambda_0 + N1 lambda_1 <= hi} (N orthonormal)
 * nearest to the origin, exactly (see the top of this file). Returns WDPSS_OK, or
 * WDPSS_INFEASIBLE with *wire the wire whose tension the null space cannot move (or -1).
 * Only the lines of bounds the origin violates are searched: at the nearest point p (if not
 * the origin) p = sum mu_i g_i over the active bounds g_i . lambda >= h_i, mu_i >= 0, so
 * 0 < |p|^2 = sum mu_i h_i and some active bound has h_i > 0, i.e. is violated at the origin;
 * p, lying on that bound's line, is that line's nearest feasible point. The lines are visited
 * farthest first (every line's distance is a lower bound of |p|^2, so the farthest line's
 * projection, if feasible, is p); the search ends at a point the KKT conditions prove optimal,
 * else it takes the best point of all the lines. */
static int polygon_nearest(const double N0[NW], const double N1[NW], const double lo[NW],
                           const double hi[NW], const double tol[NW], double best[2], int *wire)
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
            if (!inside(0.0, lo[j], hi[j], tol[j])) {
                *wire = j;
                return WDPSS_INFEASIBLE;
            }
            continue;
        }
        if (0.0 < lo[j]) {
            c = lo[j];
            code = 2 * j;
        } else if (0.0 > hi[j]) {
            c = hi[j];
            code = 2 * j + 1;
        } else {
            continue;
        }
        /* a violated (so finite) bound: its line, by decreasing distance (insertion sort) */
        dj = c * c / nn;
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
        int got = line_candidate(line[q] / 2, line[q] % 2, N0, N1, lo, hi, tol, lam);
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
    solution_and_null_space(K, rdiag, beta, rhs, s0, nsp[0], nsp[1]);
    UNROLL
    for (j = 0; j < NW; ++j) { /* the bounds on N lambda = s - s0 */
        lo[j] -= s0[j];
        hi[j] -= s0[j];
    }
    rc = polygon_nearest(nsp[0], nsp[1], lo, hi, tol, best, &wire);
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

/* Which input of wdpss_pinv_box is not finite: WDPSS_BAD_INPUT, else `otherwise` (J == NULL:
 * only b and d are checked). */
static int pinv_box_failure(const double J[NW * NC], const double b[NC], const double d[NW],
                            int otherwise)
{
    int finite = (J == NULL || finite_all(J, NW * NC)) && finite_all(b, NC) && finite_all(d, NW);
    return finite ? otherwise : WDPSS_BAD_INPUT;
}

/* The QR of the PD step's solver, packed: qr[0 .. NW NC) the reflectors and R above the
 * diagonal (column-major NW x NC, as householder_qr leaves K), qr[NW NC .. + NC) the diagonal
 * of R, qr[NW NC + NC .. + NC) the reflector scales. */
#define QR_RDIAG(qr) ((qr) + NW * NC)
#define QR_BETA(qr) ((qr) + NW * NC + NC)

int wdpss_pinv_factor(const double J[NW * NC], double qr[NW * NC + 2 * NC])
{
    int i;
    UNROLL
    for (i = 0; i < NW * NC; i += 2) {
        pair_store(qr + i, pair_load(J + i));
    }
    return householder_qr(qr, QR_RDIAG(qr), QR_BETA(qr));
}

/* The PD step's per-wire layout JF (7 x NW, column-major): column k holds wire k's row of J
 * (JF[c + 7 k] = J[k][c], c < 6) and its actuator force at zero acceleration (JF[6 + 7 k]). */
#define JF_ROWS 7
#define JF_J(JF, k, c) ((JF)[(c) + JF_ROWS * (k)])
#define JF_F0(JF, k) ((JF)[NC + JF_ROWS * (k)])

int wdpss_pinv_factor_jf(const double JF[JF_ROWS * NW], double qr[NW * NC + 2 * NC])
{
    int i, c;
    UNROLL
    for (c = 0; c < NC; ++c) {
        UNROLL
        for (i = 0; i < NW; ++i) {
            qr[i + NW * c] = JF_J(JF, i, c);
        }
    }
    return householder_qr(qr, QR_RDIAG(qr), QR_BETA(qr));
}

/* Packed upper triangle, column by column: element (i, j), i <= j, at [i + j (j + 1) / 2]. */
#define UP(i, j) ((i) + (j) * ((j) + 1) / 2)

/* x = M^-1 r by Cholesky M = U^T U (M symmetric positive definite, packed upper, destroyed).
 * Returns 0 if a pivot is not positive (or not a number). */
static int cholesky_solve(double M[21], const double r[NC], double x[NC])
{
    double y[NC], inv[NC];
    int i, j, k;
    UNROLL
    for (j = 0; j < NC; ++j) {
        double p = M[UP(j, j)];
        UNROLL
        for (k = 0; k < j; ++k) {
            p -= M[UP(k, j)] * M[UP(k, j)];
        }
        if (!(p > 0.0)) {
            return 0;
        }
        inv[j] = 1.0 / sqrt(p);
        UNROLL
        for (i = j + 1; i < NC; ++i) { /* row j of U */
            double u = M[UP(j, i)];
            UNROLL
            for (k = 0; k < j; ++k) {
                u -= M[UP(k, j)] * M[UP(k, i)];
            }
            M[UP(j, i)] = u * inv[j];
        }
    }
    UNROLL
    for (i = 0; i < NC; ++i) { /* U^T y = r */
        double acc = r[i];
        UNROLL
        for (k = 0; k < i; ++k) {
            acc -= M[UP(k, i)] * y[k];
        }
        y[i] = acc * inv[i];
    }
    UNROLL
    for (i = NC - 1; i >= 0; --i) { /* U x = y */
        double acc = y[i];
        UNROLL
        for (k = i + 1; k < NC; ++k) {
            acc -= M[UP(i, k)] * x[k];
        }
        x[i] = acc * inv[i];
    }
    return 1;
}

/* M += J^T diag(m) J (packed upper): m R^T R from the QR when every m_k is m[0] (equal_m), else
 * from JF. */
static void add_actuator_mass(const double JF[JF_ROWS * NW], const double qr[NW * NC + 2 * NC],
                              const double m[NW], int equal_m, double M[21])
{
    const double *rdiag = QR_RDIAG(qr);
    int i, j, k;
    if (equal_m) {
        UNROLL
        for (j = 0; j < NC; ++j) {
            UNROLL
            for (i = 0; i <= j; ++i) { /* (R^T R)_ij = sum_{k <= i} R_ki R_kj */
                double acc = rdiag[i] * (i == j ? rdiag[j] : qr[i + NW * j]);
                UNROLL
                for (k = 0; k < i; ++k) {
                    acc += qr[k + NW * i] * qr[k + NW * j];
                }
                M[UP(i, j)] += m[0] * acc;
            }
        }
        return;
    }
    for (j = 0; j < NC; ++j) {
        for (i = 0; i <= j; ++i) {
            double acc = 0.0;
            for (k = 0; k < NW; ++k) {
                acc += JF_J(JF, k, i) * (m[k] * JF_J(JF, k, j));
            }
            M[UP(i, j)] += acc;
        }
    }
}

/* sum_c JF_J(JF, k, c) x[c]: wire k's row of J times x (6), in pairs of coordinates. */
static double jf_row_dot(const double JF[JF_ROWS * NW], int k, const double x[NC])
{
    const double *row = JF + JF_ROWS * k;
    pair_d acc = pair_mul(pair_load(row), pair_load(x));
    acc = pair_axpy(acc, 1.0, pair_mul(pair_load(row + 2), pair_load(x + 2)));
    acc = pair_axpy(acc, 1.0, pair_mul(pair_load(row + 4), pair_load(x + 4)));
    return pair_lo(acc) + pair_hi(acc);
}

int wdpss_pinv_dynamics(const double JF[JF_ROWS * NW], const double qr[NW * NC + 2 * NC],
                        const double m[NW], int equal_m, double M[21], const double g[NC],
                        double d[NW])
{
    double r[NC], Xdd[NC];
    pair_d acc[NC / 2];
    int j, k;
    add_actuator_mass(JF, qr, m, equal_m, M);
    UNROLL
    for (j = 0; j < NC / 2; ++j) { /* r = g - J^T f0, wire by wire in pairs of coordinates */
        acc[j] = pair_set(0.0, 0.0);
    }
    UNROLL
    for (k = 0; k < NW; ++k) {
        UNROLL
        for (j = 0; j < NC / 2; ++j) {
            acc[j] = pair_axpy(acc[j], JF_F0(JF, k), pair_load(JF + JF_ROWS * k + 2 * j));
        }
    }
    UNROLL
    for (j = 0; j < NC / 2; ++j) {
        pair_store(r + 2 * j, pair_sub(pair_load(g + 2 * j), acc[j]));
    }
    if (!cholesky_solve(M, r, Xdd)) {
        return finite_all(M, 21) && finite_all(r, NC) ? WDPSS_SINGULAR : WDPSS_EVAL_ERROR;
    }
    UNROLL
    for (k = 0; k < NW; ++k) { /* d = f0 + diag(m) J Xdd */
        d[k] = JF_F0(JF, k) + m[k] * jf_row_dot(JF, k, Xdd);
    }
    return WDPSS_OK;
}

int wdpss_pinv_solve(const double qr[NW * NC + 2 * NC], const double J[NW * NC],
                     const double b[NC], const double d[NW], const double t_min[NW],
                     const double t_max[NW], double x[NW], double x0[NW], double xd[NW],
                     wdpss_qp_info *info)
{
    double nsp[2][NW], lo_x[NW], hi_x[NW], lo[NW], hi[NW], tol[NW], best[2];
    int i, j, rc, wire;

    if (x == NULL) {
        min_norm_solution(qr, QR_RDIAG(qr), QR_BETA(qr), b, x0);
    } else {
        solution_and_null_space(qr, QR_RDIAG(qr), QR_BETA(qr), b, x0, nsp[0], nsp[1]);
    }
    UNROLL
    for (j = 0; j < NW; j += 2) {
        pair_store(xd + j, pair_add(pair_load(x0 + j), pair_load(d + j)));
    }
    if (x == NULL) {
        rc = finite_pairs(x0, xd, xd) ? WDPSS_OK : pinv_box_failure(J, b, d, WDPSS_EVAL_ERROR);
        set_info(info, rc, -1);
        return rc;
    }
    /* t_min <= xd + v <= t_max  <=>  x0 + t_min - xd <= x0 + v <= x0 + t_max - xd: the
     * problem of wdpss_box_qp with M = J^T, b = J^T x0, t_ref = x0, W = I, where s0 = 0: lo and
     * hi are the bounds on v itself. */
    UNROLL
    for (j = 0; j < NW; j += 2) {
        pair_d x0j = pair_load(x0 + j), xdj = pair_load(xd + j);
        pair_d lxj = pair_add(x0j, pair_sub(pair_load(t_min + j), xdj));
        pair_d hxj = pair_add(x0j, pair_sub(pair_load(t_max + j), xdj));
        pair_store(lo_x + j, lxj);
        pair_store(hi_x + j, hxj);
        pair_store(lo + j, pair_sub(lxj, x0j));
        pair_store(hi + j, pair_sub(hxj, x0j));
    }
    UNROLL
    for (j = 0; j < NW; j += 2) { /* bound_tol(1, lo_x, hi_x), the same numbers in pairs */
        pair_d m = pair_max(pair_abs_finite(pair_load(lo_x + j)),
                            pair_abs_finite(pair_load(hi_x + j)));
        pair_store(tol + j, pair_scale(pair_add(pair_set(1.0, 1.0), m), WDPSS_TENSION_TOL));
    }
    rc = polygon_nearest(nsp[0], nsp[1], lo, hi, tol, best, &wire);
    if (rc != WDPSS_OK) {
        rc = pinv_box_failure(J, b, d, rc);
        set_info(info, rc, rc == WDPSS_BAD_INPUT ? -1 : wire);
        return rc;
    }
    UNROLL
    for (j = 0; j < NW; j += 2) { /* finish(x0, s0 = 0, ...), in pairs */
        pair_d sj = pair_mul(pair_load(nsp[0] + j), pair_set(best[0], best[0]));
        pair_d tj = pair_axpy(sj, best[1], pair_load(nsp[1] + j));
        tj = pair_add(pair_load(x0 + j), tj);
        tj = pair_min(pair_max(tj, pair_load(lo_x + j)), pair_load(hi_x + j));
        pair_store(x + j, tj);
    }
    if (!finite_pairs(x, x0, xd)) {
        rc = pinv_box_failure(J, b, d, WDPSS_EVAL_ERROR);
        set_info(info, rc, -1);
        return rc;
    }
    if (info != NULL && J != NULL) {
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

int wdpss_pinv_box(const double J[NW * NC], const double b[NC], const double d[NW],
                   const double t_min[NW], const double t_max[NW], double x[NW], double x0[NW],
                   double xd[NW], wdpss_qp_info *info)
{
    double qr[NW * NC + 2 * NC];
    int j, rc;

    set_info(info, WDPSS_BAD_INPUT, -1);
    UNROLL
    for (j = 0; j < NW; ++j) {
        if (isnan(t_min[j]) || isnan(t_max[j]) || !(t_min[j] < t_max[j])) {
            set_info(info, WDPSS_BAD_INPUT, j);
            return WDPSS_BAD_INPUT;
        }
    }
    if (wdpss_pinv_factor(J, qr) != WDPSS_OK) {
        rc = pinv_box_failure(J, b, d, WDPSS_SINGULAR);
        set_info(info, rc, -1);
        return rc;
    }
    return wdpss_pinv_solve(qr, J, b, d, t_min, t_max, x, x0, xd, info);
}
