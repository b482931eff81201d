"""Speed and correctness of flexarm's ESPRIT against its peers, side by side in one process.

Rows, on two data sets:

- the DaISy 96-009 robot arm (``tests/data/daisy/robot_arm.dat``; N = 1024, one input, one output,
  20 block rows, order 4), compared with the cross-validated modes of that folder's README;
- a closed-loop-sized window: N = 240 samples, 1 input, 3 outputs, 20 block rows, a known system with two
  lightly damped modes (1.8 Hz / 2 %, 4.5 Hz / 5 %) at 60 Hz, white input, 1 % output noise.

Methods: ``flexarm.ident.esprit`` (automatic order by the default 'stable' rule, by the 'gap' rule, and
fixed); the literal paper route (SVD of U for an explicit
U-perp, K x K, then the SVD of Y U-perp); nfoursid 1.0 (PO-MOESP); SIPPY (N4SID, MOESP, CVA); and the
floor, one ``numpy.linalg.qr(H, mode='r')`` of the stacked Hankel matrix. Then the streaming tracker's cost
per sample for growing windows, and its agreement with the batch fit.

Run: ``.venv/bin/python benchmarks/ident_speed.py`` (``pip install -e '.[bench]'`` for the peers). BLAS runs
on one thread unless OPENBLAS_NUM_THREADS / OMP_NUM_THREADS is set: at these sizes threads only add
overhead, and the measurement is steadier on a shared machine.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import contextlib  # noqa: E402
import io  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import flexarm as fa  # noqa: E402
from flexarm.ident import block_hankel  # noqa: E402

DAISY = Path(__file__).resolve().parents[1] / "tests" / "data" / "daisy"
F_REF = np.array([0.05824, 0.12672])        # f/fs of the robot arm (README)


def timed(fn, *, min_time=0.4, max_reps=200):
    """Median wall time (s) of fn() over repetitions lasting about ``min_time``; returns (median, result)."""
    out = fn()
    times = []
    t_end = time.perf_counter() + min_time
    while len(times) < max_reps and (time.perf_counter() < t_end or len(times) < 3):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def tls_shift_poles(p_s, m):
    """Eigenvalues of A from P_s1 A = P_s2 on block rows (eqs. 13-15), TLS."""
    n = p_s.shape[1]
    _, _, vh = np.linalg.svd(np.hstack([p_s[:-m], p_s[m:]]))
    v = vh.T
    return np.linalg.eigvals(-v[:n, n:] @ np.linalg.inv(v[n:, n:]))


def paper_route(y, u, block_rows, order):
    """Appendix A as printed (with the two slips corrected): explicit U-perp from the SVD of U."""
    yh, uh = block_hankel(y, block_rows), block_hankel(u, block_rows)
    _, su, vt = np.linalg.svd(uh, full_matrices=True)                 # V is K x K
    rank = int(np.sum(su > su[0] * max(uh.shape) * np.finfo(float).eps))
    u_perp = vt[rank:].T                                              # U U-perp = 0  (K x (K - r))
    p, _, _ = np.linalg.svd(yh @ u_perp, full_matrices=False)         # eq. 10
    return tls_shift_poles(p[:, :order], y.shape[1])


def nfoursid_route(y, u, block_rows, order):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    cols_u = [f"u{j}" for j in range(u.shape[1])]
    cols_y = [f"y{j}" for j in range(y.shape[1])]
    df = pd.DataFrame(np.hstack([u, y]), columns=cols_u + cols_y)
    model = NFourSID(df, output_columns=cols_y, input_columns=cols_u, num_block_rows=block_rows)
    model.subspace_identification()
    ss, _ = model.system_identification(rank=order)
    return np.linalg.eigvals(ss.a)


def sippy_route(method):
    def run(y, u, block_rows, order):
        from sippy_unipi import system_identification

        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = system_identification(y, u, method, SS_fixed_order=order, SS_f=block_rows, SS_p=block_rows)
        return np.linalg.eigvals(np.asarray(model.A))
    return run


def floor(y, u, block_rows):
    h = np.vstack([block_hankel(u, block_rows), block_hankel(y, block_rows)])
    ht = np.ascontiguousarray(h.T)
    return lambda: np.linalg.qr(ht, mode="r")


def floor_plus_eq10(y, u, block_rows):
    """The floor plus the paper's own second decomposition (eq. 10) on L22: a bound for any LQ route."""
    h = np.vstack([block_hankel(u, block_rows), block_hankel(y, block_rows)])
    ht = np.ascontiguousarray(h.T)
    n_u = u.shape[1] * block_rows

    def run():
        l22 = np.linalg.qr(ht, mode="r")[n_u:, n_u:].T
        return np.linalg.eigh(l22 @ l22.T)
    return run


def modes_of(z, dt):
    z = np.asarray(z, dtype=complex)
    z = z[z.imag > 0]
    s = np.log(z) / dt
    order = np.argsort(np.abs(s))
    s = s[order]
    return np.abs(s) / (2 * np.pi), -s.real / np.abs(s)


def window_data(seed=0, n=240):
    """3 outputs, 1 input, n samples at 60 Hz; two modes; returns y, u, the true s (Im s > 0), dt."""
    dt = 1 / 60
    rng = np.random.default_rng(seed)
    f, zeta = np.array([1.8, 4.5]), np.array([0.02, 0.05])
    w = 2 * np.pi * f
    s_true = -zeta * w + 1j * w * np.sqrt(1 - zeta**2)
    a = np.zeros((4, 4))
    for i, zi in enumerate(np.exp(s_true * dt)):
        a[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[zi.real, zi.imag], [-zi.imag, zi.real]]
    b, c = rng.standard_normal((4, 1)), rng.standard_normal((3, 4))
    u = rng.standard_normal((n, 1))
    x, y = np.zeros(4), np.empty((n, 3))
    for k in range(n):
        y[k] = c @ x
        x = a @ x + b @ u[k]
    y += 0.01 * y.std() * rng.standard_normal(y.shape)
    return y, u, s_true, dt


def table(title, rows, header):
    print(f"\n{title}")
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]

    def fmt(cells):
        return "  ".join(f"{c:<{w}}" if i == 0 else f"{c:>{w}}" for i, (c, w) in enumerate(zip(cells, widths,
                                                                                              strict=True)))

    print(fmt(header))
    print("-" * len(fmt(header)))
    for r in rows:
        print(fmt(r))


def batch_section(name, y, u, dt, block_rows, order, describe):
    t_floor, _ = timed(floor(y, u, block_rows))
    methods = [
        ("flexarm esprit (auto order)", lambda: fa.ident.esprit(y, u, dt=dt, block_rows=block_rows)),
        ("flexarm esprit (auto, 'gap' rule)",
         lambda: fa.ident.esprit(y, u, dt=dt, block_rows=block_rows, order_rule="gap")),
        ("flexarm esprit (order fixed)", lambda: fa.ident.esprit(y, u, dt=dt, block_rows=block_rows, order=order)),
        ("paper route, explicit U-perp", lambda: paper_route(y, u, block_rows, order)),
        ("nfoursid 1.0 (PO-MOESP)", lambda: nfoursid_route(y, u, block_rows, order)),
        ("SIPPY N4SID", lambda: sippy_route("N4SID")(y, u, block_rows, order)),
        ("SIPPY MOESP", lambda: sippy_route("MOESP")(y, u, block_rows, order)),
        ("SIPPY CVA", lambda: sippy_route("CVA")(y, u, block_rows, order)),
    ]
    t_eq10, _ = timed(floor_plus_eq10(y, u, block_rows))
    rows = [["floor: numpy.linalg.qr of [U; Y]^T", f"{1e3 * t_floor:.3f}", "1.0", "", ""],
            ["floor + eigh of L22 L22^T (eq. 10)", f"{1e3 * t_eq10:.3f}", f"{t_eq10 / t_floor:.1f}", "", ""]]
    for label, fn in methods:
        try:
            t, out = timed(fn)
        except ImportError as exc:
            rows.append([label, "n/a", "", "", f"not installed ({exc.name})"])
            continue
        except Exception as exc:  # a peer that fails on this data is a result too
            rows.append([label, "fails", "", "", f"{type(exc).__name__}: {str(exc)[:40]}"])
            continue
        if isinstance(out, fa.ident.ModalFit):
            z, n_found = out.z_all, out.order
        else:
            z, n_found = out, len(out)
        rows.append([label, f"{1e3 * t:.3f}", f"{t / t_floor:.1f}", str(n_found), describe(z)])
    table(name, rows, ["method", "time (ms)", "x floor", "order", "modes found"])


def tracker_section():
    rows = []
    for window in (240, 1000, 4000):
        tracker = fa.ident.ModalTracker(dt=1 / 60, window=window, block_rows=20, n_outputs=3, n_inputs=1,
                                        every=10**9)
        n = window + 3000
        y, u, _, _ = window_data(seed=1, n=n)
        tracker.update(y[:window], u[:window])
        t0 = time.perf_counter()
        for k in range(window, n):
            tracker.update(y[k], u[k])
        per_update = (time.perf_counter() - t0) / 3000
        t_fit, _ = timed(tracker.fit)
        yw, uw = y[n - window:], u[n - window:]
        t_batch, _ = timed(lambda yw=yw, uw=uw: fa.ident.esprit(yw, uw, dt=1 / 60, block_rows=20))
        rows.append([f"N = {window}", f"{1e6 * per_update:.1f}", f"{1e3 * t_fit:.3f}",
                     f"{1e3 * (per_update + t_fit):.3f}", f"{1e3 * t_batch:.3f}"])
    table("ModalTracker, 3 outputs + 1 input, 20 block rows (p = 80): cost per sample", rows,
          ["window", "update (us)", "fit (ms)", "update + fit (ms)", "batch esprit (ms)"])


def agreement_section(arm):
    rows = []
    y_long, u_long, _, dt = window_data(seed=3, n=1000)
    cases = [("3-output window data, N = 240", y_long, u_long, dt, 240, 20)]
    if arm is not None:
        cases.append(("robot arm, N = 400 windows", arm[1], arm[0], 1.0, 400, 20))
    for label, y, u, dt_, window, rows_ in cases:
        tracker = fa.ident.ModalTracker(dt=dt_, window=window, block_rows=rows_, n_outputs=y.shape[1],
                                        n_inputs=u.shape[1], every=37)
        dz, dsv, n_fits, same_order = 0.0, 0.0, 0, 0
        for k in range(y.shape[0]):
            fit = tracker.update(y[k], u[k])
            if fit is None:
                continue
            ref = fa.ident.esprit(y[k - window + 1:k + 1], u[k - window + 1:k + 1], dt=dt_, block_rows=rows_)
            n_fits += 1
            if fit.order == ref.order:
                same_order += 1
                if fit.order:
                    dz = max(dz, float(np.max(np.abs(fit.z_all - ref.z_all))))
            big = ref.singular_values > ref.noise_floor
            dsv = max(dsv, float(np.max(np.abs(fit.singular_values[big] / ref.singular_values[big] - 1))))
        rows.append([label, str(n_fits), str(same_order), f"{dz:.1e}", f"{dsv:.1e}"])
    table("ModalTracker (Gram route) against batch esprit (QR route) on the same windows", rows,
          ["data", "fits", "same order", "max |dz|", "max rel d(sigma) above floor"])


def main():
    import scipy

    print(f"flexarm {fa.__version__}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"Python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} cores, "
          f"BLAS threads {os.environ['OPENBLAS_NUM_THREADS']}")
    arm = None
    if (DAISY / "robot_arm.dat").exists():
        data = np.loadtxt(DAISY / "robot_arm.dat")
        arm = (data[:, :1], data[:, 1:])

        def describe_arm(z):
            f, zeta = modes_of(z, 1.0)
            ok = len(f) == 2 and np.allclose(f, F_REF, rtol=1e-3)
            text = ", ".join(f"{fi:.5f}/{100 * zi:.2f}%" for fi, zi in zip(f, zeta, strict=True))
            return f"{text}  [{'right' if ok else 'WRONG'}]"

        batch_section("DaISy robot arm: N = 1024, 1 input, 1 output, 20 block rows, order 4 "
                      "(reference f/fs 0.05824 / 0.12672, zeta 0.26-0.28 % / 0.45-0.46 %)",
                      arm[1], arm[0], 1.0, 20, 4, describe_arm)
    else:
        print(f"\n(DaISy data not found at {DAISY}: robot-arm rows skipped)")

    y, u, s_true, dt = window_data()

    def describe_window(z):
        z = np.asarray(z, dtype=complex)
        s = np.log(z[z.imag > 0]) / dt
        if s.size == 0:
            return "none"
        err = max(np.min(np.abs(s - s0)) / abs(s0) for s0 in s_true)
        f, zeta = modes_of(z, dt)
        text = ", ".join(f"{fi:.3f} Hz/{100 * zi:.1f}%" for fi, zi in zip(f, zeta, strict=True))
        return f"{text}  [max rel. pole error {err:.1e}]"

    batch_section("3-output window: N = 240, 1 input, 3 outputs, 20 block rows, order 4 "
                  "(truth 1.800 Hz/2.0 %, 4.500 Hz/5.0 %)", y, u, dt, 20, 4, describe_window)
    tracker_section()
    agreement_section(arm)


if __name__ == "__main__":
    main()
