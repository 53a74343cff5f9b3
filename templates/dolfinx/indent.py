# tribo — rigid indenter pressed into an elastic–plastic block (SPEC §1.2), FEniCSx dolfinx 0.5.2.
#
# Rendered by tribo (src/fe/backend/dolfinx.rs) from templates/dolfinx/indent.py; the same physics,
# inputs and outputs as templates/freefem/indent.edp (contract: templates/README.md).
# Job: {{ label }}
# Units: mm, N, MPa (N/mm²). Run: /usr/bin/python3 indent.py  (serial; mpirun -n N works too).
#
# Model
#   block [-L, L]² × [-T, 0], fixed at its base z = -T, sides and top free; P2 displacement;
#   small strain; J2 plasticity with radial return at the cell quadrature points and the
#   consistent (algorithmic) tangent; laws: elastic | perfect_plastic (σ0) | johnson_cook
#   (σ_y = A + B·ε_p^n, local Newton in t = ε_p^n bracketed by the perfectly plastic Δp).
#   Rigid indenter = lower-surface height field H(x, y) above its lowest point (origin), moved down
#   by the depth d (displacement control). Frictionless penalty contact on the top face:
#       gap g = H(x, y) − d − u_z  (x, y of the reference configuration),
#       pressure p = k·max(−g, 0),  k = penalty_factor·E/h(x, y), h = min(h_max, h_fine + grading·ρ)
#       the graded element size of block.geo at the reference x, y,
#   integrated with a 7-point triangle rule on the facets of the contact face (block.geo's tag 2:
#   the top, or its square |x|, |y| ≤ C); H is the P1 interpolant of the grid (cells split
#   along the (0,0)-(1,1) diagonal, as FreeFEM's square()), evaluated at those quadrature points once (numpy). Reaction F = ∫ p ds, area = ∫ [g < 0] ds.
#   The contact residual and tangent are assembled by hand on the top facets (exact P2 traces);
#   the volume terms by dolfinx forms with quadrature-space coefficients (σ, flow direction, θ).
#   Newton with an energy line search and tangent reuse (as the FreeFEM deck), extrapolated
#   predictor, step halving on failure; converged when ‖R‖₂ ≤ newton_rtol·‖f_contact‖₂.
#   Linear solver: MUMPS Cholesky (PETSc). Stops at the force target or the depth limit.
# Outputs (written as the run goes): steps.csv `step,d_mm,F_N,area_mm2,newton_its,cutbacks`,
# status.json (see templates/README.md; the *_s timers of this deck are wall-clock seconds).

import json
import math
import os
import time

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import basix
import ufl
import dolfinx
from dolfinx import fem, io
import dolfinx.cpp.mesh as cppmesh
import dolfinx.fem.petsc as fpetsc

T_START = time.time()
COMM = MPI.COMM_WORLD
RANK = COMM.rank

# ---------------------------------------------------------------- parameters (rendered by tribo)
MESH_XDMF = "block.xdmf"                 # tetrahedral block mesh, mm (gmsh .msh → meshio, by tribo)
HEIGHT_FILE = "heightfield.txt"          # indenter height field, mm (format: templates/README.md)
STEPS_CSV = "steps.csv"
STATUS_JSON = "status.json"
LABEL = "{{ label }}"
E = {{ e_mpa }}                          # Young's modulus, MPa
NU = {{ nu }}                            # Poisson's ratio
LAW = {{ law }}                          # 0 elastic, 1 perfectly plastic, 2 Johnson–Cook
SIGMA0 = {{ sigma0_mpa }}                # yield stress σ0 (law 1) or Johnson–Cook A (law 2), MPa
HARD_B = {{ jc_b_mpa }}                  # Johnson–Cook B, MPa
HARD_N = {{ jc_n }}                      # Johnson–Cook n
H_FINE = {{ h_fine_mm }}                 # element size at the first contact point, mm
GRADING = {{ grading }}                  # element size h = min(H_MAX, H_FINE + GRADING·ρ), ρ = √(x² + y²)
H_MAX = {{ h_max_mm }}                   # largest element size, mm
PENALTY_FACTOR = {{ penalty_factor }}    # k(x, y) = PENALTY_FACTOR·E/h(x, y), h the local element size
FORCE_TARGET = {{ force_target_n }}      # stop at this force, N
DEPTH_MAX = {{ depth_max_mm }}           # stop at this depth, mm
N_STEPS = {{ n_steps }}                  # planned equal depth increments up to DEPTH_MAX
NEWTON_RTOL = {{ newton_rtol }}          # converged when ‖R‖ ≤ rtol·‖f_contact‖
MAX_NEWTON_ITS = {{ max_newton_its }}    # Newton iterations before a step is cut
MAX_CUTBACKS = {{ max_cutbacks }}        # halvings allowed per step
FIRST_STEP = {{ first_step_mm }}         # largest first depth increment, mm (0: 1/8 of the plan)
STEP_PER_DEPTH = {{ max_step_per_depth }}  # largest increment / depth reached (0: no cap)
SPLIT_TOP = {% if split_top %}True{% else %}False{% endif %}                   # contact face = the square |x|, |y| ≤ C of the top (as block.geo's tag 2)
CONTACT_HALF_WIDTH = {{ contact_half_width_mm }}  # C, mm (used when SPLIT_TOP)
QUAD_DEG = 2                             # cell rule of the plastic state (4 points, as FreeFEM's qfV2)
CONTACT_QUAD_DEG = 5                     # triangle rule on the top facets (7 points, as FreeFEM's qf5pT)
REUSE = 0.3                              # keep the factorised tangent while ‖R‖ falls by this factor
MISS = 1000.0                            # height where the indenter is absent, mm (1 m)


def log(*a):
    if RANK == 0:
        print(*a, flush=True)


TIMERS = {"mesh_load_s": 0.0, "jit_s": 0.0, "assembly_s": 0.0, "solve_s": 0.0, "return_map_s": 0.0,
          "failed_steps_s": 0.0}
COUNTS = {"newton_its_total": 0, "cutbacks_total": 0, "tangent_assemblies": 0, "line_search_evals": 0}


def write_status(status, reason, n_steps_done, extra):
    """status.json (contract: templates/README.md), written atomically by rank 0."""
    if RANK != 0:
        return
    s = {"status": status, "reason": reason, "label": LABEL, "backend": "dolfinx",
         "backend_version": dolfinx.__version__, "ranks": COMM.size, "steps": n_steps_done}
    s.update(extra)
    s.update(COUNTS)
    s["wall_s"] = time.time() - T_START
    s["cpu_s"] = time.process_time()
    s.update(TIMERS)
    tmp = STATUS_JSON + ".tmp"
    with open(tmp, "w") as f:
        json.dump(s, f, indent=2)
    os.replace(tmp, STATUS_JSON)


# ---------------------------------------------------------------- height field
def read_height_field(path):
    """Grid header `nx ny x0 y0 dx dy` (mm), then nx·ny heights (mm), row-major, y outer."""
    with open(path) as f:
        tok = f.read().split()
    nx, ny = int(tok[0]), int(tok[1])
    x0, y0, dx, dy = (float(t) for t in tok[2:6])
    h = np.array([float(t) for t in tok[6:6 + nx * ny]]).reshape(ny, nx)
    if h.size != nx * ny:
        raise ValueError(f"{path}: expected {nx * ny} heights")
    return nx, ny, x0, y0, dx, dy, h


def height_p1(hf, x, y):
    """P1 interpolant of the grid triangulated along the (0,0)-(1,1) diagonal of every cell,
    the same rule as FreeFEM's square() mesh in the other deck (so the two backends see the same
    indenter); MISS outside the grid."""
    nx, ny, x0, y0, dx, dy, h = hf
    fx = (x - x0) / dx
    fy = (y - y0) / dy
    inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
    ix = np.clip(np.floor(fx).astype(int), 0, nx - 2)
    iy = np.clip(np.floor(fy).astype(int), 0, ny - 2)
    tx = np.clip(fx - ix, 0.0, 1.0)
    ty = np.clip(fy - iy, 0.0, 1.0)
    h00, h10 = h[iy, ix], h[iy, ix + 1]
    h01, h11 = h[iy + 1, ix], h[iy + 1, ix + 1]
    lower = h00 + tx * (h10 - h00) + ty * (h11 - h10)   # triangle (0,0),(1,0),(1,1): tx >= ty
    upper = h00 + ty * (h01 - h00) + tx * (h11 - h01)   # triangle (0,0),(0,1),(1,1): tx < ty
    v = np.where(tx >= ty, lower, upper)
    return np.where(inside, v, MISS)


# ---------------------------------------------------------------- mesh and spaces
_t = time.time()
with io.XDMFFile(COMM, MESH_XDMF, "r") as xf:
    mesh = xf.read_mesh(name="Grid")
TIMERS["mesh_load_s"] = time.time() - _t
tdim = mesh.topology.dim
mesh.topology.create_connectivity(tdim - 1, tdim)
mesh.topology.create_connectivity(tdim, tdim - 1)
xg = mesh.geometry.x
z_top = COMM.allreduce(xg[:, 2].max(), op=MPI.MAX)
z_bot = COMM.allreduce(xg[:, 2].min(), op=MPI.MIN)
tol_geo = 1e-8 * max(1.0, z_top - z_bot)

V = fem.VectorFunctionSpace(mesh, ("CG", 2))
cell = mesh.ufl_cell()
Q6e = ufl.VectorElement("Quadrature", cell, degree=QUAD_DEG, dim=6, quad_scheme="default")
Q2e = ufl.VectorElement("Quadrature", cell, degree=QUAD_DEG, dim=2, quad_scheme="default")
Q6 = fem.FunctionSpace(mesh, Q6e)
Q2 = fem.FunctionSpace(mesh, Q2e)
dxq = ufl.Measure("dx", domain=mesh,
                  metadata={"quadrature_degree": QUAD_DEG, "quadrature_scheme": "default"})
Xq, _wq = basix.make_quadrature(basix.CellType.tetrahedron, QUAD_DEG)
NQ = Xq.shape[0]
n_cells = mesh.topology.index_map(tdim).size_local + mesh.topology.index_map(tdim).num_ghosts
cells_all = np.arange(n_cells, dtype=np.int32)
q6_dofs = Q6.dofmap.list.array.reshape(n_cells, NQ)   # block dofs, cell × point
q2_dofs = Q2.dofmap.list.array.reshape(n_cells, NQ)

n_dofs_global = V.dofmap.index_map.size_global * V.dofmap.index_map_bs
log(f"mesh: {mesh.topology.index_map(tdim).size_global} tets, {n_dofs_global} dofs, "
    f"z in [{z_bot:g}, {z_top:g}], {COMM.size} rank(s)")

# Dirichlet: fixed base
base_facets = dolfinx.mesh.locate_entities_boundary(mesh, tdim - 1, lambda x: np.abs(x[2] - z_bot) < tol_geo)
base_dofs = fem.locate_dofs_topological(V, tdim - 1, base_facets)
bc = fem.dirichletbc(np.zeros(3, dtype=PETSc.ScalarType), base_dofs, V)

# ---------------------------------------------------------------- material
MU = E / (2 * (1 + NU))
LAM = E * NU / ((1 + NU) * (1 - 2 * NU))
KAPPA = LAM + 2 * MU / 3
SQ2 = math.sqrt(2.0)
I_M = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


def eps_mandel(w):
    e = ufl.sym(ufl.grad(w))
    return ufl.as_vector([e[0, 0], e[1, 1], e[2, 2], SQ2 * e[0, 1], SQ2 * e[0, 2], SQ2 * e[1, 2]])


def yield_stress(p):
    """σ_y(ε_p), MPa: σ0 + B·ε_p^n (Johnson–Cook) or σ0."""
    if LAW == 2:
        return SIGMA0 + HARD_B * p ** HARD_N
    return np.full_like(p, SIGMA0)


def return_map(eps, epsp_n, p_n):
    """Radial return (J2, isotropic hardening) at every quadrature point, Mandel 6-vectors.

    Returns σ, the unit flow direction n, θ = 1 − 3μΔp/q_tr, θ̄ = 3μ/(3μ+H) − 3μΔp/q_tr,
    the new ε_p tensor and the new equivalent plastic strain."""
    ee = eps - epsp_n
    tr = ee[..., 0] + ee[..., 1] + ee[..., 2]
    sig_tr = LAM * tr[..., None] * I_M + 2 * MU * ee
    s = sig_tr - (tr * KAPPA)[..., None] * I_M       # deviator (mean stress = κ·tr)
    s_norm = np.sqrt(np.einsum("...i,...i->...", s, s))
    q_tr = math.sqrt(1.5) * s_norm
    n = np.zeros_like(s)
    th = np.zeros(eps.shape[:-1] + (2,))
    th[..., 0] = 1.0
    if LAW == 0:
        return sig_tr, n, th, epsp_n, p_n
    sy_n = yield_stress(p_n)
    f = q_tr - sy_n
    pl = f > 1e-10 * SIGMA0
    dp = np.zeros_like(p_n)
    if np.any(pl):
        fp, qp, pn = f[pl], q_tr[pl], p_n[pl]
        if LAW == 1:
            dpp = fp / (3 * MU)
            hfac = np.ones_like(dpp)
        else:
            # Johnson–Cook: solve for t = ε_p^n (as the FreeFEM deck): the consistency condition
            # φ(t) = q_tr − 3μ(t^(1/n) − ε_p,n) − σ0 − B·t has a finite slope even at first yield,
            # where dσ_y/dε_p = nBε_p^(n−1) is infinite. Newton, bracketed by t(ε_p,n) and t of
            # the perfectly plastic Δp. (An earlier version clamped ε_p at 1e-8 inside σ_y and
            # took H = 0 below it: points that had just yielded got a perfectly plastic tangent,
            # Newton stalled at ‖R‖ ~ 0.1–1 N and steel jobs cut steps where FreeFEM did not.)
            inv_n = 1.0 / HARD_N
            lo = pn ** HARD_N
            hi = (pn + fp / (3 * MU)) ** HARD_N
            # A point is done when φ vanishes or its bracket has collapsed; a done point keeps
            # the t at which that was found. (Updating it once more after convergence, as an
            # earlier version did, sent points whose Newton step had stalled at the bracket's
            # end back to the bracket's midpoint: Δp up to 25 % off at first contact, which
            # FreeFEM, with the same equations, did not share; Newton then stalled.)
            t = 0.5 * (lo + hi)
            for _ in range(200):
                phi = qp - 3 * MU * (t ** inv_n - pn) - SIGMA0 - HARD_B * t
                done = (np.abs(phi) <= 1e-12 * SIGMA0) | (hi - lo <= 4e-16 * hi)
                if np.all(done):
                    break
                lo = np.where(phi > 0, t, lo)
                hi = np.where(phi <= 0, t, hi)
                dphi = -3 * MU * inv_n * t ** (inv_n - 1.0) - HARD_B
                cand = t - phi / dphi
                bad = (cand <= lo) | (cand >= hi)
                t = np.where(done, t, np.where(bad, 0.5 * (lo + hi), cand))
            p_new = t ** inv_n
            dpp = np.maximum(p_new - pn, 0.0)
            # 3μ/(3μ + H) with H = nBt/ε_p, i.e. 3μ·ε_p/(3μ·ε_p + nBt) (→ 0 at first yield)
            den = 3 * MU * p_new + HARD_N * HARD_B * t
            hfac = np.where(den > 0, 3 * MU * p_new / np.where(den > 0, den, 1.0), 0.0)
        dp[pl] = dpp
        nn = s[pl] / s_norm[pl][:, None]
        n[pl] = nn
        ratio = 3 * MU * dpp / qp
        th[pl, 0] = 1.0 - ratio
        th[pl, 1] = hfac - ratio
    sig = sig_tr - (2 * MU * math.sqrt(1.5) * dp)[..., None] * n
    epsp = epsp_n + (math.sqrt(1.5) * dp)[..., None] * n
    return sig, n, th, epsp, p_n + dp


# ---------------------------------------------------------------- forms
u = fem.Function(V, name="u")
du = fem.Function(V)
v = ufl.TestFunction(V)
w = ufl.TrialFunction(V)
sig_q = fem.Function(Q6)
n_q = fem.Function(Q6)
th_q = fem.Function(Q2)

ew = eps_mandel(w)
tr_w = ew[0] + ew[1] + ew[2]
I_ufl = ufl.as_vector([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
dev_w = ew - tr_w / 3.0 * I_ufl
sig_tang = KAPPA * tr_w * I_ufl + 2 * MU * th_q[0] * dev_w - 2 * MU * th_q[1] * ufl.dot(n_q, ew) * n_q
_t = time.time()
form_R = fem.form(ufl.dot(sig_q, eps_mandel(v)) * dxq)
form_K = fem.form(ufl.dot(sig_tang, eps_mandel(v)) * dxq)
eps_expr = fem.Expression(eps_mandel(u), Xq)
TIMERS["jit_s"] = time.time() - _t

A = fpetsc.create_matrix(form_K)
A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
b = fpetsc.create_vector(form_R)

ksp = PETSc.KSP().create(COMM)
ksp.setOperators(A)
ksp.setType("preonly")
ksp.getPC().setType("cholesky")
ksp.getPC().setFactorSolverType("mumps")
ksp.setFromOptions()

# plastic state at the quadrature points (cell × point × component), committed values
epsp_c = np.zeros((n_cells, NQ, 6))
p_c = np.zeros((n_cells, NQ))


def put_quadrature(fun, dofs, values):
    """Write (cell, point, comp) values into a quadrature Function through its dofmap."""
    bs = values.shape[-1]
    arr = fun.x.array
    idx = (dofs[..., None] * bs + np.arange(bs)).reshape(-1)
    arr[idx] = values.reshape(-1)


# ---------------------------------------------------------------- contact on the top facets
hf = read_height_field(HEIGHT_FILE)
K_PEN = PENALTY_FACTOR * E / H_FINE                   # penalty at the first contact point


def penalty_at(x, y):
    """k = PENALTY_FACTOR·E/h with h the graded element size of block.geo at (x, y): the same
    stiffness relative to every element in contact, so that the large elements at the edge of a
    wide contact are not over-penalised (which makes the active set chatter and Newton slow)."""
    return PENALTY_FACTOR * E / np.minimum(H_MAX, H_FINE + GRADING * np.hypot(x, y))


def on_contact_face(x):
    """The contact face of block.geo (physical surface 2): the top, or its square |x|,|y| ≤ C."""
    top = np.abs(x[2] - z_top) < tol_geo
    if SPLIT_TOP:
        c = CONTACT_HALF_WIDTH * (1 + 1e-9) + tol_geo
        top &= (np.abs(x[0]) <= c) & (np.abs(x[1]) <= c)
    return top


top_facets = dolfinx.mesh.locate_entities_boundary(mesh, tdim - 1, on_contact_face)
f2c = mesh.topology.connectivity(tdim - 1, tdim)
c2f = mesh.topology.connectivity(tdim, tdim - 1)
n_owned_cells = mesh.topology.index_map(tdim).size_local
layout = V.dofmap.dof_layout
dof_xyz = V.tabulate_dof_coordinates()
fac_geom = cppmesh.entities_to_geometry(mesh._mesh, tdim - 1, top_facets, False)
tri_X, tri_W = basix.make_quadrature(basix.CellType.triangle, CONTACT_QUAD_DEG)
NQF = tri_X.shape[0]

c_dofs, c_N, c_w, c_H, c_k = [], [], [], [], []
for fi, f in enumerate(top_facets):
    c = f2c.links(f)[0]
    if c >= n_owned_cells:
        continue
    lf = int(np.where(c2f.links(c) == f)[0][0])
    cd = V.dofmap.cell_dofs(c)[layout.entity_closure_dofs(tdim - 1, lf)]
    c_dofs.append(cd)
    vx = xg[fac_geom[fi]][:, :2]
    qp = vx[0] + np.outer(tri_X[:, 0], vx[1] - vx[0]) + np.outer(tri_X[:, 1], vx[2] - vx[0])
    jac = abs(np.cross(vx[1] - vx[0], vx[2] - vx[0]))
    c_w.append(tri_W * jac)
    c_k.append(penalty_at(qp[:, 0], qp[:, 1]))
    # exact P2 trace: interpolating quadratic through the 6 facet nodes (centred, scaled monomials)
    nod = dof_xyz[cd][:, :2]
    ctr = nod.mean(axis=0)
    sc = max(np.ptp(nod[:, 0]), np.ptp(nod[:, 1]))

    def mono(p):
        X = (p[:, 0] - ctr[0]) / sc
        Y = (p[:, 1] - ctr[1]) / sc
        return np.stack([np.ones_like(X), X, Y, X * X, X * Y, Y * Y], axis=1)
    c_N.append(mono(qp) @ np.linalg.inv(mono(nod)))
    c_H.append(height_p1(hf, qp[:, 0], qp[:, 1]))
n_cf = len(c_dofs)
c_dofs = np.array(c_dofs, dtype=np.int32).reshape(n_cf, 6)
c_zdofs = c_dofs * 3 + 2                              # local (unrolled) index of u_z
c_N = np.array(c_N).reshape(n_cf, NQF, 6)
c_w = np.array(c_w).reshape(n_cf, NQF)
c_k = np.array(c_k).reshape(n_cf, NQF)                 # penalty at each contact point, N/mm³
c_H = np.array(c_H).reshape(n_cf, NQF)
top_area = COMM.allreduce(c_w.sum(), op=MPI.SUM)
log(f"contact: {COMM.allreduce(n_cf, op=MPI.SUM)} top facets × {NQF} points, area {top_area:g} mm², "
    f"k = {K_PEN:g} N/mm³ at the first contact point")


def contact_eval(u_local, d):
    """Gap at the facet quadrature points; returns (pressure, active mask)."""
    uz = np.einsum("fqj,fj->fq", c_N, u_local[c_zdofs])
    g = c_H - d - uz
    act = g < 0
    return np.where(act, -c_k * g, 0.0), act


def contact_totals(u_local, d):
    """(force N, area mm²), summed over the ranks."""
    p, act = contact_eval(u_local, d)
    return (COMM.allreduce(float((c_w * p).sum()), op=MPI.SUM),
            COMM.allreduce(float((c_w * act).sum()), op=MPI.SUM))


# ---------------------------------------------------------------- residual and tangent
fcv = b.duplicate()                                   # contact nodal forces (ghosted like b)


def state_trial():
    """Return map at the current u (not committed); writes σ, n, θ into the quadrature Functions."""
    t0 = time.time()
    u.x.scatter_forward()
    eps = eps_expr.eval(cells_all).reshape(n_cells, NQ, 6)
    sig, n, th, epsp, p = return_map(eps, epsp_c, p_c)
    put_quadrature(sig_q, q6_dofs, sig)
    put_quadrature(n_q, q6_dofs, n)
    put_quadrature(th_q, q2_dofs, th)
    TIMERS["return_map_s"] += time.time() - t0
    return epsp, p


def residual(d):
    """Assembles R(u; d) into b (Dirichlet rows zero). Returns (‖R‖, ‖f_contact‖, trial state);
    f_contact, the vector of contact nodal forces, is the scale of the residual."""
    st = state_trial()
    t0 = time.time()
    with b.localForm() as bl:
        bl.set(0.0)
    fpetsc.assemble_vector(b, form_R)
    p, _ = contact_eval(u.x.array, d)
    fc = np.zeros_like(u.x.array)
    np.add.at(fc, c_zdofs, np.einsum("fqj,fq->fj", c_N, c_w * p))
    with b.localForm() as bl:
        bl.array[:] += fc
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fpetsc.set_bc(b, [bc], u.vector, -1.0)
    with fcv.localForm() as fl:
        fl.array[:] = fc
    fcv.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fc_norm = fcv.norm()
    rn = b.norm()
    TIMERS["assembly_s"] += time.time() - t0
    return rn, fc_norm, st


def tangent(d):
    """Consistent tangent: volume form + penalty contact by hand on the facets with active points."""
    t0 = time.time()
    A.zeroEntries()
    fpetsc.assemble_matrix(A, form_K, bcs=[bc])
    A.assemble(PETSc.Mat.AssemblyType.FLUSH)          # bc diagonal was inserted; contact adds
    _, act = contact_eval(u.x.array, d)
    kw = c_k * c_w * act
    for f in np.nonzero(act.any(axis=1))[0]:
        Ke = np.einsum("qi,q,qj->ij", c_N[f], kw[f], c_N[f])
        rows = c_zdofs[f].astype(np.int32)
        A.setValuesLocal(rows, rows, Ke, addv=PETSc.InsertMode.ADD_VALUES)
    A.assemble()
    TIMERS["assembly_s"] += time.time() - t0


def converged(rn, fcn):
    """‖R‖ ≤ rtol·‖f_c‖ (as the FreeFEM deck, with the same floor 1e-12 N when nothing touches)."""
    return math.isfinite(rn) and rn <= NEWTON_RTOL * max(fcn, 1e-12)


def newton(d):
    """Solves R(u; d) = 0 from the current u (the predictor), as the FreeFEM deck does: the
    consistent tangent is reassembled on the first iteration of an attempt and whenever ‖R‖ fell
    by less than REUSE in the last iteration (otherwise the factorisation is reused); line search
    on the incremental energy, s(α) = −du·R(u + α·du) (s(0) = R·K⁻¹·R > 0): α = 1 unless
    s(1) < −s(0)/4, else regula falsi towards s = 0.
    Returns (converged, iterations, trial plastic state at the solution, last ‖R‖, ‖f_c‖)."""
    rn, fcn, st = residual(d)
    rprev = rn
    its, fresh = 0, False
    while not converged(rn, fcn):
        if its >= MAX_NEWTON_ITS or not math.isfinite(rn):
            return False, its, st, rn, fcn
        its += 1
        if not fresh or rn > REUSE * rprev:
            tangent(d)
            fresh = True
            COUNTS["tangent_assemblies"] += 1
        t0 = time.time()
        b.scale(-1.0)
        ksp.solve(b, du.vector)
        TIMERS["solve_s"] += time.time() - t0
        if ksp.getConvergedReason() < 0:
            return False, its, st, rn, fcn
        du.x.scatter_forward()
        s0 = du.vector.dot(b)                          # b = −R here
        u0 = u.x.array.copy()
        u.x.array[:] = u0 + du.x.array
        rn_new, fcn_new, st_new = residual(d)
        s_hi = -du.vector.dot(b)
        if s0 > 0 and s_hi < -0.25 * s0:
            a_lo, s_lo, a_hi = 0.0, s0, 1.0
            for _ls in range(5):
                alpha = a_lo + (a_hi - a_lo) * s_lo / (s_lo - s_hi)
                alpha = max(a_lo + 0.05 * (a_hi - a_lo), min(alpha, a_hi - 0.05 * (a_hi - a_lo)))
                u.x.array[:] = u0 + alpha * du.x.array
                rn_new, fcn_new, st_new = residual(d)
                COUNTS["line_search_evals"] += 1
                s_a = -du.vector.dot(b)
                if abs(s_a) <= 0.25 * s0:
                    break
                if s_a > 0:
                    a_lo, s_lo = alpha, s_a
                else:
                    a_hi, s_hi = alpha, s_a
        rprev, rn, fcn, st = rn, rn_new, fcn_new, st_new
    return True, its, st, rn, fcn


# ---------------------------------------------------------------- load stepping
if RANK == 0:
    csv = open(STEPS_CSV, "w")
    csv.write("step,d_mm,F_N,area_mm2,newton_its,cutbacks\n")
    csv.flush()
# planned increment DEPTH_MAX/N_STEPS; the first step is FIRST_STEP (at most 1/8 of the plan) and
# each step that converges without a cut doubles the next one, up to the plan and up to
# STEP_PER_DEPTH times the depth reached (as the FreeFEM deck), so that the small-force end of
# the curve is resolved and the return map's error, first order in the relative increment, stays
# bounded
dd_plan = DEPTH_MAX / N_STEPS
dd_first = dd_plan / 8 if FIRST_STEP <= 0 else min(dd_plan / 8, FIRST_STEP)
dd = dd_first
dd_min = dd_first * 0.5 ** MAX_CUTBACKS                # smaller increments: the job has stalled
d_conv, d_last = 0.0, 0.0                             # converged depth, its last increment
u_conv = np.zeros_like(u.x.array)
u_old = np.zeros_like(u.x.array)
F_cur = 0.0
step = 0
failed, fail_msg, reason = False, "", "depth_limit"
while d_conv < DEPTH_MAX * (1 - 1e-9) and F_cur < FORCE_TARGET:
    cuts = 0
    while True:
        t_try = time.time()
        d_try = min(dd, DEPTH_MAX - d_conv)
        d_new = d_conv + d_try
        if d_last > 0:                                # extrapolated predictor
            u.x.array[:] = u_conv + (d_try / d_last) * (u_conv - u_old)
        else:
            u.x.array[:] = u_conv
        ok, its, st, rn, fcn = newton(d_new)
        COUNTS["newton_its_total"] += its
        if ok:
            break
        TIMERS["failed_steps_s"] += time.time() - t_try
        cuts += 1
        dd = 0.5 * d_try
        log(f"  cut back: d = {d_new:.6g} mm, ‖R‖ = {rn:.3g} vs {NEWTON_RTOL:g}·{fcn:.3g}; "
            f"new increment {dd:.4g} mm")
        if dd < dd_min and cuts <= MAX_CUTBACKS:
            failed = True
            fail_msg = (f"job {LABEL}: step {step + 1} at d = {d_new:.6g} mm: stalled, the depth "
                        f"increment fell to {dd:.3g} mm, below {dd_min:.3g} mm (the first increment "
                        f"halved {MAX_CUTBACKS} times); residual {rn:.4g} > {NEWTON_RTOL:g} x {fcn:.4g}")
            break
        if cuts > MAX_CUTBACKS:
            failed = True
            fail_msg = (f"step {step + 1} at d = {d_new:.6g} mm: residual {rn:.4g} > {NEWTON_RTOL:g} x "
                        f"{fcn:.4g} after {MAX_CUTBACKS} halvings")
            break
    if failed:
        break
    epsp_c[:], p_c[:] = st                            # commit the plastic state
    u_old, u_conv = u_conv, u.x.array.copy()
    d_last, d_conv = d_new - d_conv, d_new
    step += 1
    COUNTS["cutbacks_total"] += cuts
    F_cur, area = contact_totals(u.x.array, d_conv)
    if RANK == 0:
        csv.write(f"{step},{d_conv:.10g},{F_cur:.10g},{area:.10g},{its},{cuts}\n")
        csv.flush()
    log(f"step {step}: d = {d_conv:.6g} mm, F = {F_cur:.6g} N, area = {area:.5g} mm², its {its}, "
        f"cuts {cuts}, t = {time.time() - T_START:.1f} s")
    if cuts == 0:
        dd = min(dd_plan, 2 * dd)
        if STEP_PER_DEPTH > 0:
            dd = min(dd, max(dd_first, STEP_PER_DEPTH * d_conv))
    if F_cur >= FORCE_TARGET:
        reason = "force_target"

if RANK == 0:
    csv.close()
n_tets = mesh.topology.index_map(tdim).size_global
n_verts = mesh.topology.index_map(0).size_global
info = {"dofs": int(n_dofs_global), "vertices": int(n_verts), "tetrahedra": int(n_tets)}
if failed:
    write_status("failed", fail_msg, step, info)
else:
    write_status("completed", reason, step, info)
log(f"{'failed: ' + fail_msg if failed else 'completed: ' + reason}; {step} steps, "
    f"{time.time() - T_START:.1f} s")
