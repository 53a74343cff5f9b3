#!/usr/bin/python3
"""A straightforward scipy implementation of tribo's dynamics model
(docs/model.md §2) for the cost comparison of docs/validation/scaling.md.

The same model as `tribo simulate` with the defaults (the paper's test 1):
the specimen's vertical motion (Eq. 3) on particles that are carried by the
disc or roll between the bodies (Eq. 4 sampling, Eq. 6 rolling angle), the
curve library interpolated over orientation exactly as docs/model.md §1.4
(spherical Delaunay weights of the support vectors, h*(F) = Σ g_i·h_i(F)
linear in F between the grid points, its inverse F_load(h), extended along
the last segment), the Eq. 2 load/unload weight, the chamfers, the 2 µm
switching band of the contact test, the inlet restraint with the edge-gap
hold load, re-entry with redraw and the initial-overlap redraw.

Integration: scipy.integrate.solve_ivp(method="BDF") with the analytic
Jacobian of the same structure (dF/dh, ∂q/∂ż2, ∂Φ'/∂z2), the same rtol and
absolute scales (rtol × 1 mm, 0.3 m/s, m2·0.3 m/s, 1 rad), restarted at
every event: positional events (footprint entry/exit, re-entry) at their
analytic times, contact and hold events as one terminal event function
(the smallest margin of all particles to their thresholds).

What differs from tribo (exactly):
* random numbers: numpy's PCG64 (seeded) instead of one ChaCha8 stream per
  particle, so the run is another sample of the same model: compare
  statistics (mean F_N / F_g, mean and std of h0), not time series;
* scipy locates events only where the margin changes sign between step
  ends (a contact that starts and ends within one step is missed; tribo
  also checks the interior extremum of each clearance); when scipy reports
  a root at the very start of a segment with no particle within 1 nm of
  its threshold, the next 1 µs is integrated without events;
* the rolling angles of all rolling particles are folded into their anchor
  rotations at every restart (exact: rolling about e_ρ(θ) and turning about
  z commute as in docs/model.md §2.3), so the ODE holds only the rolling
  particles' angles;
* no per-particle histories, topography or summary file: the script
  prints one JSON line with the statistics and its CPU time.

Usage: scripts/scipy_reference.py [--library PATH] [--travel 0.5]
       [--np 30] [--seed 1] [--rtol 1e-5]
"""

import argparse
import json
import math
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial import ConvexHull

# docs/model.md §2.1 defaults (SimConfig::default in src/dynamics/config.rs).
V_T, F_G, G = 0.12, 300.0, 9.81
X_C, Y_C, R_REF = -0.1, 0.0, 0.1
HALF_Y, HALF_X = 0.010, 0.015
CHAMFER_W, CHAMFER_TAN = 1.2e-3, math.tan(math.radians(30.0))
R_MIN, R_MAX, TH_MIN, TH_MAX = 0.085, 0.1154, -0.177, 0.118
H0_INITIAL, OUTPUT_DT = 3.9e-3, 2e-4
SWITCH_BAND = 2e-6
EVENT_TOL = 1e-13
CARRIED, ROLLING, HELD = 0, 1, 2


class Curves:
    """The curve library in evaluation form (docs/model.md §1.4)."""

    def __init__(self, path):
        lib = json.load(open(path))
        self.f = np.array(lib["force_grid_n"])
        self.h = np.array([o["h_m"] for o in lib["orientations"]])  # (n_or, n_f)
        r = np.array([o["r_body"] for o in lib["orientations"]], dtype=float)
        r /= np.linalg.norm(r, axis=1)[:, None]
        self.facets = ConvexHull(r).simplices  # (n_fac, 3)
        a, b, c = (r[self.facets[:, i]] for i in range(3))
        # Barycentric coordinates of the ray along q: q·(r_b × r_c), ...
        self.normals = np.stack([np.cross(b, c), np.cross(c, a), np.cross(a, b)], axis=1)

    def heights(self, q):
        """h*(F_j) for unit orientations q (P, 3): (P, n_f)."""
        lam = np.einsum("fij,pj->pfi", self.normals, q)  # (P, n_fac, 3)
        best = np.argmax(lam.min(axis=2), axis=1)
        lb = np.maximum(lam[np.arange(len(q)), best], 0.0)
        g = lb / lb.sum(axis=1)[:, None]
        idx = self.facets[best]  # (P, 3)
        return np.einsum("pi,pij->pj", g, self.h[idx])

    @staticmethod
    def force_load(hs, f, gap):
        """F_load(gap) and dF/dgap for curves hs (P, n_f) (decreasing in F)."""
        n = hs.shape[1]
        out_f = np.zeros(len(gap))
        out_d = np.zeros(len(gap))
        loaded = gap < hs[:, 0]
        for p in np.nonzero(loaded)[0]:
            h = hs[p]
            # j with h[j] > gap >= h[j+1]; the last segment beyond the grid.
            j = int(np.searchsorted(-h, -gap[p], side="left")) - 1
            j = min(max(j, 0), n - 2)
            slope = (f[j + 1] - f[j]) / (h[j + 1] - h[j])
            out_f[p] = f[j] + slope * (gap[p] - h[j])
            out_d[p] = slope
        return out_f, out_d


def chamfer_rise(y):
    flat = HALF_Y - CHAMFER_W
    return np.minimum(np.maximum(np.abs(y) - flat, 0.0), CHAMFER_W) * CHAMFER_TAN


FULL_RISE = CHAMFER_W * CHAMFER_TAN


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_axis(u, phi):
    ux, uy = u
    k = np.array([[0.0, 0.0, uy], [0.0, 0.0, -ux], [-uy, ux, 0.0]])
    return np.eye(3) + math.sin(phi) * k + (1.0 - math.cos(phi)) * (k @ k)


def rotation_eq4(rng):
    """R = R_z(γ)·R*(α, β) of Eq. 4 (orient::rotation_star: r(α, β) → e_z)."""
    alpha = 2.0 * math.pi * rng.random()
    beta = math.acos(min(max(2.0 * rng.random() - 1.0, -1.0), 1.0)) - math.pi / 2
    gamma = 2.0 * math.pi * rng.random()
    r = np.array([math.cos(beta) * math.cos(alpha), math.cos(beta) * math.sin(alpha), math.sin(beta)])
    # A rotation taking r to e_z (R*·r = e_z); the spin about z is random anyway.
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(r, z)
    s, c = np.linalg.norm(v), float(r @ z)
    if s < 1e-15:
        rs = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
        rs = np.eye(3) + s * k + (1 - c) * (k @ k)
    return rot_z(gamma) @ rs


def footprint_intervals(rho):
    half = math.pi / 2
    cand = [-half, half]
    for yv in (-HALF_Y, HALF_Y):
        s = (yv - Y_C) / rho
        if abs(s) <= 1:
            cand.append(math.asin(s))
    for xv in (-HALF_X, HALF_X):
        c = (xv - X_C) / rho
        if abs(c) <= 1:
            a = math.acos(c)
            cand += [a, -a]
    cand = sorted(set(a for a in cand if abs(a) <= half))
    out = []
    for a0, a1 in zip(cand, cand[1:]):
        mid = 0.5 * (a0 + a1)
        x, y = X_C + rho * math.cos(mid), Y_C + rho * math.sin(mid)
        if not (abs(x) <= HALF_X and abs(y) <= HALF_Y):
            continue
        if out and abs(out[-1][1] - a0) < 1e-15:
            out[-1][1] = a1
            continue
        inlet = abs(Y_C + rho * math.sin(a0) + HALF_Y) < 1e-12
        out.append([a0, a1, inlet])
    return out


class Particle:
    def __init__(self, rng):
        self.rho = math.sqrt((R_MAX**2 - R_MIN**2) * rng.random() + R_MIN**2)
        self.theta_a = (TH_MAX - TH_MIN) * rng.random() + TH_MIN
        self.rot_a = rotation_eq4(rng)
        self.t_a = 0.0
        self.motion = CARRIED
        self.intervals = footprint_intervals(self.rho)
        self.current = None
        self.next_iv = 0
        self.inside = False
        self.t_next = math.inf
        self.kind_next = None

    def omega_pos(self, omega):
        return {CARRIED: omega, ROLLING: 0.5 * omega, HELD: 0.0}[self.motion]


class Model:
    def __init__(self, curves, n, seed, rtol, travel):
        self.c = curves
        self.n, self.rtol = n, rtol
        self.omega = V_T / R_REF
        self.m2 = F_G / G
        self.t_end = travel / V_T
        self.rng = np.random.default_rng(seed)
        self.p = [Particle(self.rng) for _ in range(n)]
        self.counts = dict(flips=0, positional=0, segments=0, bdf_steps=0, rhs=0, redraws=0)
        self.skip_events_until = -1.0

    # --- per-particle geometry -------------------------------------------
    def theta(self, k, t):
        p = self.p[k]
        return p.theta_a + p.omega_pos(self.omega) * (t - p.t_a)

    def h0_of(self, k):
        p = self.p[k]
        q = (p.rot_a.T @ np.array([0.0, 0.0, 1.0]))[None, :]
        return self.c.heights(q)[0]

    def set_motion(self, k, m):
        p = self.p[k]
        p.motion = m
        if m != ROLLING:
            p.hs = self.h0_of(k)

    def reanchor(self, k, t, phi, theta_exact=None):
        p = self.p[k]
        spin = 0.0 if p.motion == HELD else p.omega_pos(self.omega) * (t - p.t_a)
        roll = np.eye(3)
        if p.motion == ROLLING:
            roll = rot_axis((math.cos(p.theta_a), math.sin(p.theta_a)), phi)
        th = self.theta(k, t) if theta_exact is None else theta_exact
        p.rot_a = rot_z(spin) @ roll @ p.rot_a
        p.theta_a, p.t_a = th, t

    def locate(self, k, t):
        p = self.p[k]
        th = self.theta(k, t)
        p.current, p.inside, p.next_iv = None, False, len(p.intervals)
        for i, iv in enumerate(p.intervals):
            if iv[0] <= th < iv[1]:
                p.current, p.inside, p.next_iv = i, True, i + 1
                break
            if iv[0] > th:
                p.next_iv = i
                break

    def schedule(self, k, t):
        p = self.p[k]
        w = p.omega_pos(self.omega)
        if w <= 0:
            p.t_next, p.kind_next = math.inf, None
            return
        th = self.theta(k, t)
        target, kind = TH_MAX, "reentry"
        if p.current is not None:
            if p.intervals[p.current][1] < target:
                target, kind = p.intervals[p.current][1], "exit"
        elif p.next_iv < len(p.intervals) and p.intervals[p.next_iv][0] < target:
            target, kind = p.intervals[p.next_iv][0], "enter"
        p.t_next, p.kind_next = t + max((target - th) / w, 0.0), kind

    # --- forces ------------------------------------------------------------
    def evaluate(self, t, z2, v, phis, rolling, listed):
        """Forces of the listed particles: F_N, Σ dF/dz, Σ dF/dv, Φ rates,
        ∂Φ'/∂z2 (rolling) and each particle's margin to its event threshold."""
        if not listed:
            return 0.0, 0.0, 0.0, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0)
        ps = [self.p[k] for k in listed]
        hs = np.empty((len(ps), len(self.c.f)))
        roll_q, roll_rows = [], []
        pos = {k: i for i, k in enumerate(rolling)}
        gap = np.empty(len(ps))
        speed = np.array([self.omega * p.rho for p in ps])
        for i, (k, p) in enumerate(zip(listed, ps)):
            if p.motion == HELD:
                gap[i] = z2 + FULL_RISE
            else:
                th = p.theta_a + p.omega_pos(self.omega) * (t - p.t_a)
                gap[i] = z2 + chamfer_rise(Y_C + p.rho * math.sin(th))
            if p.motion == ROLLING:
                phi = phis[pos[k]]
                ux, uy = math.cos(p.theta_a), math.sin(p.theta_a)
                col = np.array([-math.sin(phi) * uy, math.sin(phi) * ux, math.cos(phi)])
                roll_q.append(p.rot_a.T @ col)
                roll_rows.append(i)
            else:
                hs[i] = p.hs
        if roll_rows:
            hs[roll_rows] = self.c.heights(np.array(roll_q))
        fl, dfl = Curves.force_load(hs, self.c.f, gap)
        rel = np.sqrt(speed**2 + v * v)
        q = np.clip(0.5 - 0.5 * v / rel, 0.0, 1.0)
        dq = -0.5 * speed**2 / rel**3
        clear = gap - hs[:, 0]
        motion = np.array([p.motion for p in ps])
        margin = np.where(
            motion == HELD, -clear, np.where(motion == CARRIED, clear + EVENT_TOL, SWITCH_BAND - clear)
        )
        fn = q * fl
        rate = np.zeros(len(rolling))
        dphi = np.zeros(len(rolling))
        for i in roll_rows:
            j = pos[listed[i]]
            rate[j] = speed[i] / gap[i]
            dphi[j] = -speed[i] / gap[i] ** 2
        return fn.sum(), (q * dfl).sum(), (fl * dq).sum(), rate, dphi, margin, fl

    # --- the run -------------------------------------------------------------
    def run(self):
        z2, v, qint = H0_INITIAL, 0.0, 0.0
        for k, p in enumerate(self.p):
            self.set_motion(k, CARRIED)
            self.locate(k, 0.0)
            if p.inside:
                th = p.theta_a
                gap = z2 + chamfer_rise(Y_C + p.rho * math.sin(th))
                while p.hs[0] >= gap:
                    p.rot_a = rotation_eq4(self.rng)
                    self.set_motion(k, CARRIED)
                    self.counts["redraws"] += 1
            self.schedule(k, 0.0)
        t = 0.0
        out_t = np.arange(0.0, self.t_end + 1e-12, OUTPUT_DT)
        out_fn, out_h0 = [], []
        next_out = 0
        atol_base = np.array([1e-3, 0.3, self.m2 * 0.3])
        while t < self.t_end:
            listed = [k for k, p in enumerate(self.p) if p.inside or p.motion == HELD]
            rolling = [k for k in listed if self.p[k].motion == ROLLING]
            # Particles past their threshold at the segment start switch now
            # (scipy's events need a sign change inside the segment).
            *_, margin, _ = self.evaluate(t, z2, v, np.zeros(len(rolling)), rolling, listed)
            past = [listed[i] for i in np.nonzero(margin <= 0.0)[0]]
            if past:
                for k in past:
                    self.switch(k, t)
                continue
            t_pos = min(p.t_next for p in self.p)
            t_stop = min(t_pos, self.t_end)
            y0 = np.concatenate([[z2, v, qint], np.zeros(len(rolling))])
            atol = self.rtol * np.concatenate([atol_base, np.ones(len(rolling))])

            def fun(tt, y):
                self.counts["rhs"] += 1
                fn, _, _, rate, _, _, _ = self.evaluate(tt, y[0], y[1], y[3:], rolling, listed)
                return np.concatenate([[y[1], -G + fn / self.m2, fn], rate])

            def jac(tt, y):
                _, a, b, _, dphi, _, _ = self.evaluate(tt, y[0], y[1], y[3:], rolling, listed)
                m = len(y)
                j = np.zeros((m, m))
                j[0, 1] = 1.0
                j[1, 0], j[1, 1] = a / self.m2, b / self.m2
                j[2, 0], j[2, 1] = a, b
                j[3:, 0] = dphi
                return j

            def event(tt, y):
                *_, margin, _ = self.evaluate(tt, y[0], y[1], y[3:], rolling, listed)
                return margin.min() if len(margin) else 1.0

            event.terminal, event.direction = True, -1
            fired = False
            t0_seg = t
            use_events = t >= self.skip_events_until
            if not use_events:
                t_stop = min(t_stop, self.skip_events_until)
            if t_stop > t:
                sol = solve_ivp(
                    fun, (t, t_stop), y0, method="BDF", jac=jac, rtol=self.rtol, atol=atol,
                    events=event if use_events else None, dense_output=True, first_step=None,
                    max_step=1e-4 / (self.omega * R_MAX),
                )
                self.counts["segments"] += 1
                self.counts["bdf_steps"] += len(sol.t) - 1
                t1 = sol.t[-1]
                fired = sol.status == 1
                while next_out < len(out_t) and out_t[next_out] <= t1 + 1e-12:
                    to = out_t[next_out]
                    yo = sol.sol(to)
                    fn, *_ = self.evaluate(to, yo[0], yo[1], yo[3:], rolling, listed)
                    out_fn.append(fn)
                    out_h0.append(yo[0])
                    next_out += 1
                y1 = sol.y[:, -1]
            else:
                t1, y1 = t, y0
            z2, v, qint = y1[0], y1[1], y1[2]
            phis = y1[3:]
            if z2 <= 0:
                raise SystemExit(f"specimen on the disc at t = {t1}")
            # Fold the rolling angles into the anchors (exact, module docs).
            for j, k in enumerate(rolling):
                self.reanchor(k, t1, phis[j])
            t = t1
            if fired:
                *_, margin, _ = self.evaluate(t, z2, v, np.zeros(len(rolling)), rolling, listed)
                i = int(np.argmin(margin))
                if margin[i] <= 1e-9:
                    self.switch(listed[i], t)
                elif t1 <= t0_seg:
                    # scipy reported a root at the segment start with no
                    # margin within 1 nm of its threshold: step past it
                    # without events (at most 1 µs).
                    self.skip_events_until = min(t_stop, t + 1e-6)
            for k, p in enumerate(self.p):
                if p.t_next <= t + 1e-13 * (1 + t):
                    self.positional(k, t, z2)
        m = np.array(out_fn)
        h = np.array(out_h0)
        return dict(
            mean_fn_over_fg=float(m.mean() / F_G), h0_mean_mm=float(h.mean() * 1e3),
            h0_std_um=float(h.std() * 1e6), samples=len(m), **self.counts,
        )

    def switch(self, k, t):
        """Contact onset/release or hold release of particle k at time t."""
        p = self.p[k]
        self.reanchor(k, t, 0.0)
        if p.motion == HELD:
            self.set_motion(k, CARRIED)
            p.inside = True
        else:
            self.set_motion(k, ROLLING if p.motion == CARRIED else CARRIED)
            self.counts["flips"] += 1
        self.schedule(k, t)

    def positional(self, k, t, z2):
        p = self.p[k]
        self.counts["positional"] += 1
        if p.kind_next == "enter":
            iv = p.intervals[p.next_iv]
            self.reanchor(k, t, 0.0, iv[0])
            p.current, p.next_iv = p.next_iv, p.next_iv + 1
            if iv[2] and p.hs[0] > z2 + FULL_RISE:
                self.set_motion(k, HELD)
                p.inside = False
            else:
                p.inside = True
                gap = z2 + chamfer_rise(Y_C + p.rho * math.sin(iv[0]))
                if gap < p.hs[0]:
                    self.set_motion(k, ROLLING)
        elif p.kind_next == "exit":
            self.reanchor(k, t, 0.0, p.intervals[p.current][1])
            self.set_motion(k, CARRIED)
            p.current, p.inside = None, False
        elif p.kind_next == "reentry":
            self.reanchor(k, t, 0.0, TH_MAX)
            p.theta_a -= TH_MAX - TH_MIN
            p.rho = math.sqrt((R_MAX**2 - R_MIN**2) * self.rng.random() + R_MIN**2)
            p.rot_a = rotation_eq4(self.rng)
            p.intervals = footprint_intervals(p.rho)
            self.set_motion(k, CARRIED)
            self.locate(k, t)
        self.schedule(k, t)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--library", default="results/example-particle/library.json")
    ap.add_argument("--travel", type=float, default=0.5)
    ap.add_argument("--np", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rtol", type=float, default=1e-5)
    a = ap.parse_args()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    model = Model(Curves(a.library), a.np, a.seed, a.rtol, a.travel)
    res = model.run()
    res.update(cpu_s=time.process_time() - cpu0, wall_s=time.perf_counter() - wall0,
               travel_m=a.travel, n_particles=a.np, rtol=a.rtol)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
