"""The engine's Newton system in C: band assembly, banded LU and solves (run-time sizes).

LAPACK's ``dgbtrf`` on the collocation Jacobian (n = 4 (N d + 1), kl = ku = 4d + 1) runs its
unblocked path (kl < the block size), one BLAS call per column: ~2.3 ms at N = 87, d = 5, of
which most is call overhead and arithmetic on the band's structural zeros (an interval's rows
touch 4 (d + 1) of the band's 2 kl + ku + 1 columns).  The same algorithm (``dgbtf2``: the same
pivots, in the same order) written as plain loops that skip a zero multiplier, with the band
assembled in C from the point function's output, costs a fraction of it.  It is the
factorisation of the exported re-planner (:mod:`aeroassist.solvers.export`, ``gbtrf``) with the
sizes as arguments, compiled once with the system compiler and cached (key: a hash of the
source).  Without a working compiler the engine keeps LAPACK (:func:`kernel` returns None).

The engine's default factorisation is the condensed one (``aa_cfactor``/``aa_csolve``): each
interval's 4 (d - 1) interior unknowns are eliminated inside the interval's 4 d rows (row
pivoting within the interval, as collocation codes such as COLNEW do), which leaves a band in
the N + 1 mesh-point nodes with kl = ku = 5, factored by ``aa_gbtrf``.  The same linear system
with about a third of the band LU's arithmetic (N = 87, d = 5: 0.26 ms against 0.54 ms with
the band assembly, measured on the shared 2-core machine); a pivot inside an interval below
1e-13 of the interval block's largest entry falls back to the band LU, which pivots across
intervals.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .fast import CACHE_DIR

SOURCE = r"""
#include <math.h>
#include <string.h>

#define AB(i, j) ab[(kv + (i) - (j)) + (long)(j) * ld]

/* The collocation Jacobian (engine._Mesh.band) in LAPACK band storage (ld, n), column-major,
 * from the point function's raw output out (rows, M), row-major (M >= n_pts points):
 * df_c/dz_cp at point p is out[(4 + c + 4 cp) M + p].  exit_w: NULL for the exact exit rows,
 * else the penalty weights (2). */
void aa_band(int N, int d, const double *h, const double *A, const double *out, long M,
             int kl, int ku, int ld, double *ab, const double *exit_w) {
  const int n = 4 * (N * d + 1), kv = kl + ku;
  memset(ab, 0, sizeof(double) * (size_t)ld * n);
  for (int k = 0; k < N; ++k)
    for (int j = 1; j <= d; ++j)
      for (int c = 0; c < 4; ++c) {
        int row = 2 + 4 * (k * d + j - 1) + c;
        for (int cp = 0; cp < 4; ++cp) {
          AB(row, 4 * k * d + cp) = (c == cp) ? -1.0 : 0.0;
          const double *J = out + (long)(4 + c + 4 * cp) * M + k * d;
          for (int l = 1; l <= d; ++l) {
            double v = ((j == l && c == cp) ? 1.0 : 0.0) - h[k] * A[(j - 1) * d + (l - 1)] * J[l];
            AB(row, 4 * (k * d + l) + cp) = v;
          }
        }
      }
  AB(0, 0) = 1.0;
  AB(1, 1) = 1.0;
  if (exit_w == 0) {
    AB(n - 2, n - 4) = 1.0;
    AB(n - 1, n - 3) = 1.0;
  } else { /* d/dz of p(e2) - exit_w (z(e2) - target) */
    AB(n - 2, n - 4) = -exit_w[0];
    AB(n - 1, n - 3) = -exit_w[1];
    AB(n - 2, n - 2) = 1.0;
    AB(n - 1, n - 1) = 1.0;
  }
}

/* The collocation residual (engine._Mesh.residual): W (4, n_pts) row-major, the rates f in
 * the first 4 rows of out (rows, M) row-major; r (n) point-major. */
void aa_residual(int N, int d, const double *h, const double *A, const double *W,
                 const double *out, long M, const double *ts, const double *te,
                 const double *exit_w, double *r) {
  const long np_ = (long)N * d + 1;
  const int n = 4 * (N * d + 1);
  r[0] = W[0] - ts[0];
  r[1] = W[np_] - ts[1];
  for (int k = 0; k < N; ++k)
    for (int j = 1; j <= d; ++j)
      for (int c = 0; c < 4; ++c) {
        const double *Wc = W + c * np_ + (long)k * d;
        const double *Fc = out + c * M + (long)k * d;
        double s = 0.0;
        for (int l = 1; l <= d; ++l) s += A[(j - 1) * d + (l - 1)] * Fc[l];
        r[2 + 4 * (k * d + j - 1) + c] = Wc[j] - Wc[0] - h[k] * s;
      }
  const long e = np_ - 1;
  if (exit_w == 0) {
    r[n - 2] = W[e] - te[0];
    r[n - 1] = W[np_ + e] - te[1];
  } else {
    r[n - 2] = W[2 * np_ + e] - exit_w[0] * (W[e] - te[0]);
    r[n - 1] = W[3 * np_ + e] - exit_w[1] * (W[np_ + e] - te[1]);
  }
}

/* Banded LU with partial pivoting (LAPACK's dgbtf2); 0 or the 1-based index of the first zero
 * pivot.  piv is 0-based. */
int aa_gbtrf(int n, int kl, int ku, int ld, double *ab, int *piv) {
  const int kv = kl + ku;
  int info = 0, ju = 0;
  /* dgbtf2 zeroes the fill-in rows of the first columns */
  for (int j = ku + 1; j < (kv < n ? kv : n); ++j)
    for (int i = kv - j; i < kl; ++i) ab[i + (long)j * ld] = 0.0;
  for (int j = 0; j < n; ++j) {
    if (j + kv < n)
      for (int i = 0; i < kl; ++i) ab[i + (long)(j + kv) * ld] = 0.0;
    int km = kl < n - 1 - j ? kl : n - 1 - j;
    int jp = 0;
    double amax = fabs(ab[kv + (long)j * ld]);
    for (int i = 1; i <= km; ++i) {
      double a = fabs(ab[kv + i + (long)j * ld]);
      if (a > amax) amax = a, jp = i;
    }
    piv[j] = j + jp;
    if (ab[kv + jp + (long)j * ld] != 0.0) {
      int top = j + ku + jp < n - 1 ? j + ku + jp : n - 1;
      if (top > ju) ju = top;
      if (jp != 0)
        for (int jj = j; jj <= ju; ++jj) {
          double *a = &ab[kv + jp + j - jj + (long)jj * ld];
          double *b = &ab[kv + j - jj + (long)jj * ld];
          double t = *a;
          *a = *b;
          *b = t;
        }
      if (km > 0) {
        double rp = 1.0 / ab[kv + (long)j * ld];
        double *l = &ab[kv + 1 + (long)j * ld];
        for (int i = 0; i < km; ++i) l[i] *= rp;
        for (int jj = j + 1; jj <= ju; ++jj) {
          double *col = &ab[kv + j - jj + (long)jj * ld];
          double u = col[0];
          if (u != 0.0)
            for (int i = 0; i < km; ++i) col[1 + i] -= l[i] * u;
        }
      }
    } else if (info == 0) {
      info = j + 1;
    }
  }
  return info;
}

/* The pivoted forward substitution of a unit lower factor, in place on x: steps j = 0..steps-1
 * swap x[j] with x[piv[j]], then x[j + i] -= L(j + i, j) x[j] for i = 1..min(kl, n - 1 - j),
 * where L(j + i, j) = a[j col + i row] (the band factors: a = ab + kl + ku, col = ld, row = 1;
 * an interval's dense row-major factors: a = L, col = nc + 1, row = nc). */
static void aa_lower(int steps, int n, int kl, const int *piv, const double *a, long col,
                     long row, double *x) {
  for (int j = 0; j < steps; ++j) {
    int lm = kl < n - 1 - j ? kl : n - 1 - j;
    int l = piv[j];
    if (l != j) {
      double t = x[l];
      x[l] = x[j];
      x[j] = t;
    }
    double xj = x[j];
    if (xj != 0.0)
      for (int i = 1; i <= lm; ++i) x[j + i] -= a[j * col + i * row] * xj;
  }
}

/* Solve with the factors of aa_gbtrf (dgbtrs, no transpose), in place. */
void aa_gbtrs(int n, int kl, int ku, int ld, const double *ab, const int *piv, double *x) {
  const int kv = kl + ku;
  aa_lower(n - 1, n, kl, piv, ab + kv, ld, 1, x);
  for (int j = n - 1; j >= 0; --j) {
    if (x[j] != 0.0) {
      x[j] /= ab[kv + (long)j * ld];
      double t = x[j];
      int i0 = j - kv > 0 ? j - kv : 0;
      for (int i = i0; i < j; ++i) x[i] -= t * ab[kv + i - j + (long)j * ld];
    }
  }
}

/* The condensed factorisation of the collocation Jacobian (the same matrix as aa_band): on each
 * interval k the 4 (d - 1) unknowns of the interior nodes are eliminated from its 4 d rows by
 * Gaussian elimination with row pivoting inside the interval (the local matrix: rows (j, c),
 * j = 1..d; columns the interior nodes l = 1..d-1, then the nodes l = 0 and l = d, the mesh
 * points k and k + 1), leaving 4 rows in the mesh-point unknowns; those 4 (N + 1) rows with the
 * boundary rows form a band with kl = ku = 5, factored by aa_gbtrf.  loc (N, 4d, 4(d+1)) row
 * major, lpiv (N, 4(d-1)), abc (16, 4(N+1)) column major, cpiv (4(N+1)).  Returns 0, -1 for a
 * pivot in an interval below 1e-13 of its block's largest entry (or not finite), or the band's
 * aa_gbtrf code. */
int aa_cfactor(int N, int d, const double *h, const double *A, const double *out, long M,
               const double *exit_w, double *loc, int *lpiv, double *abc, int *cpiv) {
  const int nr = 4 * d, ni = 4 * (d - 1), nc = 4 * (d + 1), nn = 4 * (N + 1);
  const int kl = 5, ku = 5, ld = 16, kv = 10;
  memset(abc, 0, sizeof(double) * (size_t)ld * nn);
  for (int k = 0; k < N; ++k) {
    double *L = loc + (long)k * nr * nc;
    int *pv = lpiv + (long)k * ni;
    for (int j = 1; j <= d; ++j)
      for (int c = 0; c < 4; ++c) {
        double *row = L + ((j - 1) * 4 + c) * nc;
        for (int l = 0; l <= d; ++l) {
          int col0 = l == 0 ? ni : (l == d ? ni + 4 : (l - 1) * 4);
          for (int cp = 0; cp < 4; ++cp) {
            double v;
            if (l == 0) {
              v = (c == cp) ? -1.0 : 0.0;
            } else {
              const double Jv = out[(long)(4 + c + 4 * cp) * M + (long)k * d + l];
              v = ((j == l && c == cp) ? 1.0 : 0.0) - h[k] * A[(j - 1) * d + (l - 1)] * Jv;
            }
            row[col0 + cp] = v;
          }
        }
      }
    double big = 0.0; /* a pivot below 1e-13 of the block's largest entry: let the band LU,
                         which pivots across intervals, factor the matrix */
    for (int i = 0; i < nr * nc; ++i)
      if (fabs(L[i]) > big) big = fabs(L[i]);
    for (int q = 0; q < ni; ++q) {
      int p = q;
      double amax = fabs(L[q * nc + q]);
      for (int r = q + 1; r < nr; ++r) {
        double a = fabs(L[r * nc + q]);
        if (a > amax) amax = a, p = r;
      }
      pv[q] = p;
      if (!(amax > 1e-13 * big)) return -1;
      if (p != q) /* columns q.. only: the multipliers stay where they were made (dgbtf2) */
        for (int c = q; c < nc; ++c) {
          double t = L[q * nc + c];
          L[q * nc + c] = L[p * nc + c];
          L[p * nc + c] = t;
        }
      const double *rq = L + q * nc;
      const double rp = 1.0 / rq[q];
      for (int r = q + 1; r < nr; ++r) {
        double *rr = L + r * nc;
        double m = rr[q] * rp;
        rr[q] = m;
        if (m != 0.0)
          for (int c = q + 1; c < nc; ++c) rr[c] -= m * rq[c];
      }
    }
    for (int i = 0; i < 4; ++i) {
      const double *rr = L + (ni + i) * nc;
      int grow = 2 + 4 * k + i;
      for (int m = 0; m < 8; ++m) {
        int gcol = 4 * k + m;
        abc[(kv + grow - gcol) + (long)gcol * ld] = rr[ni + m];
      }
    }
  }
#define ABC(i, j) abc[(kv + (i) - (j)) + (long)(j) * ld]
  ABC(0, 0) = 1.0;
  ABC(1, 1) = 1.0;
  if (exit_w == 0) {
    ABC(nn - 2, nn - 4) = 1.0;
    ABC(nn - 1, nn - 3) = 1.0;
  } else {
    ABC(nn - 2, nn - 4) = -exit_w[0];
    ABC(nn - 1, nn - 3) = -exit_w[1];
    ABC(nn - 2, nn - 2) = 1.0;
    ABC(nn - 1, nn - 1) = 1.0;
  }
#undef ABC
  return aa_gbtrf(nn, kl, ku, ld, abc, cpiv);
}

/* Solve with the factors of aa_cfactor: b (n) in the residual's row order in, x (n) in the
 * point-major unknown order out; work (N 4d + 4 (N + 1)). */
void aa_csolve(int N, int d, const double *loc, const int *lpiv, const double *abc,
               const int *cpiv, const double *b, double *x, double *work) {
  const int nr = 4 * d, ni = 4 * (d - 1), nc = 4 * (d + 1), nn = 4 * (N + 1);
  const int n = 4 * (N * d + 1);
  double *y = work + (long)N * nr;
  y[0] = b[0];
  y[1] = b[1];
  y[nn - 2] = b[n - 2];
  y[nn - 1] = b[n - 1];
  for (int k = 0; k < N; ++k) {
    const double *L = loc + (long)k * nr * nc;
    const int *pv = lpiv + (long)k * ni;
    double *v = work + (long)k * nr;
    memcpy(v, b + 2 + 4L * k * d, sizeof(double) * nr);
    aa_lower(ni, nr, nr, pv, L, nc + 1, nc, v);
    for (int i = 0; i < 4; ++i) y[2 + 4 * k + i] = v[ni + i];
  }
  aa_gbtrs(nn, 5, 5, 16, abc, cpiv, y);
  for (int k = 0; k < N; ++k) {
    const double *L = loc + (long)k * nr * nc;
    double *v = work + (long)k * nr;
    const double *yj = y + 4 * k; /* nodes k (4) and k + 1 (4): contiguous */
    double xi[4 * 8];
    for (int q = ni - 1; q >= 0; --q) {
      const double *rq = L + q * nc;
      double t = v[q];
      for (int c = q + 1; c < ni; ++c) t -= rq[c] * xi[c];
      for (int m = 0; m < 8; ++m) t -= rq[ni + m] * yj[m];
      xi[q] = t / rq[q];
    }
    double *xk = x + 4L * k * d;
    for (int c = 0; c < 4; ++c) xk[c] = yj[c];
    memcpy(xk + 4, xi, sizeof(double) * ni);
  }
  for (int c = 0; c < 4; ++c) x[n - 4 + c] = y[nn - 4 + c];
}
"""

_KERNEL: list = []

#: Compiler flags (part of the cache key).  -O3 vectorises the condensation's row updates
#: (aa_cfactor 0.46 against 0.60 ms at -O2 at N = 87, d = 5, load 6; the same IEEE arithmetic:
#: no -ffast-math, and baseline x86-64 has no fused multiply-add to contract into).
FLAGS = "-O3"


class Kernel:
    """The compiled routines of :data:`SOURCE` with numpy arguments (see the C comments)."""

    def __init__(self, path: str) -> None:
        lib = ctypes.CDLL(path)
        p, i, lg = ctypes.c_void_p, ctypes.c_int, ctypes.c_long
        self._band = lib.aa_band
        self._band.argtypes = [i, i, p, p, p, lg, i, i, i, p, p]
        self._band.restype = None
        self._trf = lib.aa_gbtrf
        self._trf.argtypes = [i, i, i, i, p, p]
        self._trf.restype = i
        self._trs = lib.aa_gbtrs
        self._trs.argtypes = [i, i, i, i, p, p, p]
        self._trs.restype = None
        self._res = lib.aa_residual
        self._res.argtypes = [i, i, p, p, p, p, lg, p, p, p, p]
        self._res.restype = None
        self._cf = lib.aa_cfactor
        self._cf.argtypes = [i, i, p, p, p, lg, p, p, p, p, p]
        self._cf.restype = i
        self._cs = lib.aa_csolve
        self._cs.argtypes = [i, i, p, p, p, p, p, p, p]
        self._cs.restype = None
        self._lib = lib

    def residual(self, N, d, h, A, W, out, t_start, t_end, exit_w=None) -> np.ndarray:
        """The collocation residual (a new array) from the nodes ``W`` (4, n_pts) and the rates
        in the first rows of ``out`` (rows, M), C order."""
        W = np.ascontiguousarray(W, dtype=float)
        ts = np.ascontiguousarray(t_start, dtype=float)
        te = np.ascontiguousarray(t_end, dtype=float)
        r = np.empty(4 * W.shape[1])
        self._res(
            N,
            d,
            h.ctypes.data,
            A.ctypes.data,
            W.ctypes.data,
            out.ctypes.data,
            out.shape[1],
            ts.ctypes.data,
            te.ctypes.data,
            None if exit_w is None else exit_w.ctypes.data,
            r.ctypes.data,
        )
        return r

    def band(self, N, d, h, A, out, kl, ku, ld, ab, exit_w=None) -> None:
        """Assemble the Jacobian into ``ab`` (ld, n), Fortran order, from ``out`` (rows, M),
        C order (all float64 and contiguous; ``A`` C order)."""
        self._band(
            N,
            d,
            h.ctypes.data,
            A.ctypes.data,
            out.ctypes.data,
            out.shape[1],
            kl,
            ku,
            ld,
            ab.ctypes.data,
            None if exit_w is None else exit_w.ctypes.data,
        )

    def factor(self, ab, kl, ku, piv) -> int:
        """LU of ``ab`` in place (``piv`` int32, 0-based); 0 or the first zero pivot (1-based)."""
        return self._trf(ab.shape[1], kl, ku, ab.shape[0], ab.ctypes.data, piv.ctypes.data)

    def solve(self, ab, kl, ku, piv, b) -> np.ndarray:
        """``A^-1 b`` from the factors (a new array)."""
        x = np.array(b, dtype=float, order="C")
        self._trs(ab.shape[1], kl, ku, ab.shape[0], ab.ctypes.data, piv.ctypes.data, x.ctypes.data)
        return x


    def condensed(self, N, d, h, A, out, exit_w=None):
        """Factor the Jacobian by condensation (``aa_cfactor``): ``(info, solve)``, info != 0 for
        a zero pivot; ``solve(b)`` returns ``J^-1 b`` (a new array)."""
        nr, ni, nc, nn = 4 * d, 4 * (d - 1), 4 * (d + 1), 4 * (N + 1)
        loc = np.empty(N * nr * nc)
        lpiv = np.empty(N * ni, dtype=np.int32)
        abc = np.empty(16 * nn)
        cpiv = np.empty(nn, dtype=np.int32)
        work = np.empty(N * nr + nn)
        info = self._cf(
            N,
            d,
            h.ctypes.data,
            A.ctypes.data,
            out.ctypes.data,
            out.shape[1],
            None if exit_w is None else exit_w.ctypes.data,
            loc.ctypes.data,
            lpiv.ctypes.data,
            abc.ctypes.data,
            cpiv.ctypes.data,
        )
        n = 4 * (N * d + 1)
        args = (loc.ctypes.data, lpiv.ctypes.data, abc.ctypes.data, cpiv.ctypes.data)
        keep = (loc, lpiv, abc, cpiv, work)

        def solve(b, keep=keep) -> np.ndarray:
            b = np.ascontiguousarray(b, dtype=float)
            x = np.empty(n)
            self._cs(N, d, *args, b.ctypes.data, x.ctypes.data, work.ctypes.data)
            return x

        return info, solve


def kernel() -> Kernel | None:
    """The compiled kernel (built once per cache folder and loaded once per process), or None
    when no C compiler works."""
    if _KERNEL:
        return _KERNEL[0]
    key = hashlib.sha256((SOURCE + FLAGS).encode()).hexdigest()[:16]
    lib = CACHE_DIR / f"engine_band_{key}.so"
    try:
        if not lib.exists():
            CACHE_DIR.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory() as tmp:
                src = Path(tmp) / "band.c"
                src.write_text(SOURCE)
                out = Path(tmp) / "band.so"
                cc = os.environ.get("CC", "gcc")
                subprocess.run(
                    [cc, FLAGS, "-fPIC", "-shared", str(src), "-o", str(out), "-lm"],
                    check=True,
                    capture_output=True,
                )
                tmp_lib = lib.with_suffix(f".{os.getpid()}.tmp")
                shutil.copyfile(out, tmp_lib)
                os.replace(tmp_lib, lib)  # atomic: concurrent workers never load a partial file
        k = Kernel(str(lib))
    except (OSError, subprocess.CalledProcessError):
        k = None
    _KERNEL.append(k)
    return k
