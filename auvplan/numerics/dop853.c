/* SciPy's DOP853 (scipy.integrate.DOP853, SciPy >= 1.11) stepped in C.
 *
 * Appended by auvplan/kernels.py (:func:`dop853_function`) to the C code CasADi
 * generates for a right-hand side AUVPLAN_RHS(arg = {y, p, t}, res = {y_dot}); the
 * macros AUVPLAN_RHS, AUVPLAN_NARG and AUVPLAN_NRES are defined before this file.
 *
 * The method is SciPy's, line for line: its Butcher tableau (passed in from
 * auvplan/numerics/dop853_tableau.py, SciPy's numbers), its initial step
 * (common.select_initial_step), its step-size control (RungeKutta._step_impl: SAFETY
 * 0.9, factors in [0.2, 10], exponent -1/8, no growth right after a rejection), its
 * error norm (DOP853._estimate_error_norm: the 5th- and 3rd-order estimates blended)
 * and its dense output (DOP853._dense_output_impl, Dop853DenseOutput). Only the
 * Python overhead of each step is gone. tests/test_kernels.py compares the two.
 *
 * auvplan_dop853 integrates y' = f(t, y, p) from t = 0 to t_bound and also
 *   - stops with code 3 when |y[dom_index]| >= dom_limit after a step (dom_index < 0:
 *     no check), the state leaving the model's valid domain;
 *   - writes y at the increasing times at[0..n_at) (0 < at <= t_bound) from the dense
 *     output of the step that contains each (SciPy's Dop853DenseOutput);
 *   - with keep, records every accepted step as (t_old, t, y_old[n], F[7 n]): the
 *     coefficients of Dop853DenseOutput (at most cap records, code 5 beyond).
 *
 * Return codes: 0 done, 1 the right-hand side failed, 2 a step below the spacing of
 * the floating-point numbers (SciPy's TOO_SMALL_STEP), 3 domain, 4 non-finite state,
 * 5 record capacity.
 */
#include <math.h>
#include <string.h>

#define DOP_N_STAGES 12
#define DOP_N_EXTENDED 16
#define DOP_POWER 7
#define DOP_SAFETY 0.9
#define DOP_MIN_FACTOR 0.2
#define DOP_MAX_FACTOR 10.0
#define DOP_EXPONENT (-1.0 / 8.0)  /* -1 / (error_estimator_order + 1), order 7 */

static int dop_f(double t, const double* y, const double* p, double* out,
                 casadi_int* iw, double* w) {
  const casadi_real* arg[AUVPLAN_NARG];
  casadi_real* res[AUVPLAN_NRES];
  double tt = t;
  memset(arg, 0, sizeof(arg));
  memset(res, 0, sizeof(res));
  arg[0] = y;
  arg[1] = p;
  arg[2] = &tt;
  res[0] = out;
  return AUVPLAN_RHS(arg, res, iw, w, 0);
}

static double dop_rms(const double* x, const double* scale, casadi_int n) {
  double s = 0.0;
  casadi_int i;
  for (i = 0; i < n; ++i) {
    double v = x[i] / scale[i];
    s += v * v;
  }
  return sqrt(s) / sqrt((double)n);
}

/* stage s of a step of size h from (t, y): K[s] = f(t + C[s] h, y + h sum_j<s A[s][j]
 * K[j]) (rk_step's stages, and _dense_output_impl's extra ones); tmp: n doubles */
static inline int dop_stage(casadi_int s, double t, double h, const double* y,
                            double* K, const double* A, const double* C,
                            const double* p, double* tmp, casadi_int n, casadi_int* iw,
                            double* w) {
  casadi_int i, j;
  for (i = 0; i < n; ++i) {
    double dy = 0.0;
    for (j = 0; j < s; ++j) dy += K[j * n + i] * A[s * DOP_N_EXTENDED + j];
    tmp[i] = y[i] + dy * h;
  }
  return dop_f(t + C[s] * h, tmp, p, K + s * n, iw, w);
}

/* tab: A (16 x 16, row-major), C (16), B (12), E3 (13), E5 (13), D (4 x 16) */
int auvplan_dop853(casadi_int n, const double* p, const double* y0, double t_bound,
                   double rtol, const double* atol, const double* tab,
                   const double* at, casadi_int n_at, double* y_at,
                   casadi_int dom_index, double dom_limit,
                   casadi_int keep, casadi_int cap, double* rec,
                   casadi_int* counts, double* y_end, double* work,
                   casadi_int* iw, double* w) {
  const double* A = tab;
  const double* C = A + DOP_N_EXTENDED * DOP_N_EXTENDED;
  const double* B = C + DOP_N_EXTENDED;
  const double* E3 = B + DOP_N_STAGES;
  const double* E5 = E3 + DOP_N_STAGES + 1;
  const double* D = E5 + DOP_N_STAGES + 1;
  double* K = work;                               /* (16, n) stages */
  double* y = K + DOP_N_EXTENDED * n;             /* y at t */
  double* y_new = y + n;
  double* tmp = y_new + n;
  double* scale = tmp + n;
  double* F = scale + n;                          /* (7, n) dense coefficients */
  double t = 0.0, h_abs, h = 0.0, t_new;
  casadi_int i, j, s, k_at = 0, n_steps = 0, n_rec = 0, n_fun = 0;
  int code = 0;

  memcpy(y, y0, n * sizeof(double));
  counts[0] = counts[1] = counts[2] = 0;
  if (t_bound <= 0.0) {
    memcpy(y_end, y, n * sizeof(double));
    return 0;
  }
  /* f = fun(t0, y0), into K[0] (the first stage of the first step) */
  if (dop_f(t, y, p, K, iw, w)) return 1;
  ++n_fun;
  /* common.select_initial_step(order = 7, max_step = inf, direction = 1) */
  {
    double d0, d1, d2, h0, h1;
    for (i = 0; i < n; ++i) scale[i] = atol[i] + fabs(y[i]) * rtol;
    d0 = dop_rms(y, scale, n);
    d1 = dop_rms(K, scale, n);
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (h0 > t_bound) h0 = t_bound;
    for (i = 0; i < n; ++i) tmp[i] = y[i] + h0 * K[i];
    if (dop_f(t + h0, tmp, p, y_new, iw, w)) return 1;
    ++n_fun;
    for (i = 0; i < n; ++i) y_new[i] -= K[i];
    d2 = dop_rms(y_new, scale, n) / h0;
    if (d1 <= 1e-15 && d2 <= 1e-15) {
      h1 = h0 * 1e-3 > 1e-6 ? h0 * 1e-3 : 1e-6;
    } else {
      h1 = pow(0.01 / (d1 > d2 ? d1 : d2), 1.0 / 8.0);
    }
    h_abs = 100 * h0;
    if (h1 < h_abs) h_abs = h1;
    if (t_bound < h_abs) h_abs = t_bound;
  }
  while (t < t_bound) {
    /* RungeKutta._step_impl */
    double min_step = 10 * fabs(nextafter(t, INFINITY) - t);
    int accepted = 0, rejected = 0;
    if (h_abs < min_step) h_abs = min_step;
    while (!accepted) {
      double err5 = 0.0, err3 = 0.0, error_norm;
      if (h_abs < min_step) { code = 2; goto out; }
      h = h_abs;
      t_new = t + h;
      if (t_new - t_bound > 0) t_new = t_bound;
      h = t_new - t;
      h_abs = fabs(h);
      /* rk_step: K[0] holds f(t, y) */
      for (s = 1; s < DOP_N_STAGES; ++s) {
        if (dop_stage(s, t, h, y, K, A, C, p, tmp, n, iw, w)) return 1;
        ++n_fun;
      }
      for (i = 0; i < n; ++i) {
        double dy = 0.0;
        for (j = 0; j < DOP_N_STAGES; ++j) dy += K[j * n + i] * B[j];
        y_new[i] = y[i] + h * dy;
      }
      if (dop_f(t + h, y_new, p, K + DOP_N_STAGES * n, iw, w)) return 1;
      ++n_fun;
      /* DOP853._estimate_error_norm */
      for (i = 0; i < n; ++i) {
        double e5 = 0.0, e3 = 0.0, sc;
        sc = atol[i] + (fabs(y[i]) > fabs(y_new[i]) ? fabs(y[i]) : fabs(y_new[i])) * rtol;
        for (j = 0; j <= DOP_N_STAGES; ++j) {
          e5 += K[j * n + i] * E5[j];
          e3 += K[j * n + i] * E3[j];
        }
        e5 /= sc;
        e3 /= sc;
        err5 += e5 * e5;
        err3 += e3 * e3;
      }
      if (err5 == 0.0 && err3 == 0.0) {
        error_norm = 0.0;
      } else {
        error_norm = h_abs * err5 / sqrt((err5 + 0.01 * err3) * (double)n);
      }
      if (error_norm < 1) {
        double factor;
        if (error_norm == 0) {
          factor = DOP_MAX_FACTOR;
        } else {
          factor = DOP_SAFETY * pow(error_norm, DOP_EXPONENT);
          if (factor > DOP_MAX_FACTOR) factor = DOP_MAX_FACTOR;
        }
        if (rejected && factor > 1) factor = 1;
        h_abs *= factor;
        accepted = 1;
      } else {
        double factor = DOP_SAFETY * pow(error_norm, DOP_EXPONENT);
        /* Python's max(MIN_FACTOR, nan) is MIN_FACTOR, as fmax's */
        h_abs *= fmax(DOP_MIN_FACTOR, factor);
        rejected = 1;
      }
    }
    ++n_steps;
    /* the dense output of this step, where asked for */
    if (keep || (k_at < n_at && at[k_at] <= t_new)) {
      const double* f_old = K;
      const double* f_new = K + DOP_N_STAGES * n;
      for (s = DOP_N_STAGES + 1; s < DOP_N_EXTENDED; ++s) {
        if (dop_stage(s, t, h, y, K, A, C, p, tmp, n, iw, w)) return 1;
        ++n_fun;
      }
      for (i = 0; i < n; ++i) {
        double dy = y_new[i] - y[i];
        F[i] = dy;
        F[n + i] = h * f_old[i] - dy;
        F[2 * n + i] = 2 * dy - h * (f_new[i] + f_old[i]);
        for (s = 0; s < 4; ++s) {
          double acc = 0.0;
          for (j = 0; j < DOP_N_EXTENDED; ++j) acc += D[s * DOP_N_EXTENDED + j] * K[j * n + i];
          F[(3 + s) * n + i] = h * acc;
        }
      }
      /* Dop853DenseOutput._call_impl at the sample times of this step */
      while (k_at < n_at && at[k_at] <= t_new) {
        double x = (at[k_at] - t) / (t_new - t);
        double* out = y_at + k_at * n;
        for (i = 0; i < n; ++i) {
          double v = 0.0;
          for (s = 0; s < DOP_POWER; ++s) {
            v += F[(DOP_POWER - 1 - s) * n + i];
            v *= (s % 2 == 0) ? x : 1 - x;
          }
          out[i] = v + y[i];
        }
        ++k_at;
      }
      if (keep) {
        double* r;
        if (n_rec >= cap) { code = 5; goto out; }
        r = rec + n_rec * (2 + 8 * n);
        r[0] = t;
        r[1] = t_new;
        memcpy(r + 2, y, n * sizeof(double));
        memcpy(r + 2 + n, F, DOP_POWER * n * sizeof(double));
        ++n_rec;
      }
    }
    /* the step is taken: FSAL, f(t_new, y_new) is the next step's first stage */
    t = t_new;
    memcpy(y, y_new, n * sizeof(double));
    memcpy(K, K + DOP_N_STAGES * n, n * sizeof(double));
    if (dom_index >= 0 && !(dom_limit - fabs(y[dom_index]) > 0.0)) { code = 3; goto out; }
  }
  for (i = 0; i < n; ++i) {
    if (!isfinite(y[i])) { code = 4; goto out; }
  }
out:
  counts[0] = n_steps;
  counts[1] = n_rec;
  counts[2] = n_fun;
  memcpy(y_end, y, n * sizeof(double));
  return code;
}

/* auvplan_dop853_chain: pieces k = 0 .. n_pieces - 1 integrated one after the other,
 * y continuing from each piece's end into the next: before piece k, y += jumps[k]
 * (jumps may be 0), its atol is atol_factor * max(atol_floor, max |y|) on every
 * component, then y' = f(t, y, P[k]) from t = 0 to lengths[k] with the states at its
 * G times at[k] (increasing, in (0, lengths[k]]) written to y_at[k] (G x n). What the
 * exact Hessian's adjoint needs (one piece per forward step, on that step's
 * interpolant), in one call. ybuf: n doubles of scratch. Return codes as above. */
int auvplan_dop853_chain(casadi_int n, casadi_int n_p, casadi_int n_pieces,
                         const double* P, const double* lengths, const double* jumps,
                         const double* y0, double rtol, double atol_factor,
                         double atol_floor, const double* tab, const double* at,
                         casadi_int G, double* y_at, double* atol, double* ybuf,
                         casadi_int* counts, double* y_end, double* work,
                         casadi_int* iw, double* w) {
  casadi_int k, i, steps = 0, fun = 0;
  int code;
  memcpy(y_end, y0, n * sizeof(double));
  for (k = 0; k < n_pieces; ++k) {
    double m = atol_floor;
    if (jumps) for (i = 0; i < n; ++i) y_end[i] += jumps[k * n + i];
    for (i = 0; i < n; ++i) if (fabs(y_end[i]) > m) m = fabs(y_end[i]);
    for (i = 0; i < n; ++i) atol[i] = atol_factor * m;
    memcpy(ybuf, y_end, n * sizeof(double));
    code = auvplan_dop853(n, P + k * n_p, ybuf, lengths[k], rtol, atol, tab, at + k * G,
                          G, y_at + k * G * n, -1, 0.0, 0, 0, 0, counts, y_end, work,
                          iw, w);
    steps += counts[0];
    fun += counts[2];
    if (code) {
      counts[0] = steps;
      counts[2] = fun;
      return code;
    }
  }
  counts[0] = steps;
  counts[1] = 0;
  counts[2] = fun;
  return 0;
}
