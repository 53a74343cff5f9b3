# tribo — rigid indenter pressed into an elastic–plastic block (SPEC §1.2), FEniCSx dolfinx 0.5.2,
# FINITE STRAIN.
#
# Rendered by tribo (src/fe/backend/dolfinx.rs) from templates/dolfinx/indent_finite.py; the same
# inputs and outputs as templates/dolfinx/indent.py (contract: templates/README.md), large-deformation
# kinematics instead of small strain.
# Job: {{ label }}
# Units: mm, N, MPa (N/mm²). Run: /usr/bin/python3 indent.py  (serial; mpirun -n N works too).
#
# Model
#   block [-L, L]² × [-T, 0] (reference configuration X), fixed at its base z = -T, sides and top
#   free; P2 displacement; total Lagrangian: F = I + Grad u, residual ∫ P : Grad v dX.
#   Finite-strain J2 plasticity, multiplicative F = Fe·Fp, logarithmic (Hencky) elastic strain,
#   exponential-map return (Simo 1992): per quadrature point, trial b_e = F·Cp⁻¹ₙ·Fᵀ, its
#   eigen-decomposition gives the trial log strains ε_tr = ½ ln λ²; the radial return of the small-
#   strain deck acts on them unchanged (Kirchhoff stress τ, yield on √(3/2)|dev τ|); then
#   b_e = Σ exp(2ε_e,a) n_a⊗n_a, Cp⁻¹ = F⁻¹·b_e·F⁻ᵀ, P = τ·F⁻ᵀ. Laws: elastic (Hencky
#   hyperelastic) | perfect_plastic (σ0) | johnson_cook (σ_y = A + B·ε_p^n in Kirchhoff stress vs
#   log plastic strain; local Newton in t = ε_p^n bracketed by the perfectly plastic Δp).
#   Tangent: per-point forward-difference derivative dP/dF of the whole return map (9 perturbed
#   returns, step 1e-7), symmetrised (the algorithmic tangent of this model has major symmetry).
#   The return map and its tangent run in C (finite_return.c next to this deck, compiled with cffi
#   at start-up): a point-by-point loop that numpy's batched 3×3 eigh and inv cannot vectorise.
#   Element inversion (det F ≤ 0 at a quadrature point) fails the Newton attempt: the step is cut,
#   and after max_cutbacks halvings the job fails with a message naming it.
#   Rigid indenter = lower-surface height field H(x, y) above its lowest point (origin), moved down
#   by the depth d (displacement control). Frictionless penalty contact on the top face, on the
#   deformed surface:
#       gap g = H(X + u_x, Y + u_y) − d − u_z  (the indenter height at the current x, y),
#       pressure p = k·max(−g, 0),  k = penalty_factor·E/h(x, y), h = min(h_max, h_fine + grading·ρ)
#       the graded element size of block.geo at the reference x, y,
#   force on the block p·(−∂H/∂x, −∂H/∂y, 1) per reference area (the gradient of the penalty
#   energy ½k⟨−g⟩²), tangent k·c·cᵀ with c = (−∂H/∂x, −∂H/∂y, 1) (curvature of H neglected);
#   integrated with a 7-point triangle rule on the reference facets of the contact face (block.geo's
#   tag 2: the top, or its square |x|, |y| ≤ C); H is evaluated with its gradient at the current
#   position of those points at every residual. H is the posed convex hull when tribo gives its
#   planes (hull_planes.txt: H = max_i plane_i, smoothed to H_ε = ε·ln Σ exp(plane_i/ε), C∞ and
#   within ε·ln m above H, so that the normal of a contact point sliding across a hull edge turns
#   smoothly instead of jumping), else the P1 interpolant of the grid (cells split along the
#   (0,0)-(1,1) diagonal, as FreeFEM's square()). Reaction F = ∫ p dS (vertical force on the
#   indenter), area = ∫ [g < 0] dS (reference area of the touching surface).
#   The contact residual and tangent are assembled by hand on the top facets (exact P2 traces);
#   the volume terms by dolfinx forms with quadrature-space coefficients (P, dP/dF).
#   Newton with an energy line search and tangent reuse (as the FreeFEM deck), extrapolated
#   predictor, step halving on failure; converged when ‖R‖₂ ≤ newton_rtol·‖f_contact‖₂.
#   Under a sharp vertex a full Newton correction can leave the neighbourhood of the iterate by far
#   more than the depth and invert elements, and the tangent of such iterates is indefinite. So a
#   correction is capped at |du|max ≤ max(Δd, h_fine) (Δd the step's depth increment), halved while
#   it would more than double ‖R‖, and where the LDLᵀ factorisation shows negative pivots (MUMPS
#   INFOG(12)) the tangent is shifted, A + μ·|diag A| with μ = 10⁻⁴, 10⁻³, … ≤ 10, until it has
#   none (a converged state has none, so the solution is that of the unmodified problem).
#   Linear solver: MUMPS Cholesky (PETSc). Stops at the force target or the depth limit.
# Outputs (written as the run goes): steps.csv `step,d_mm,F_N,area_mm2,newton_its,cutbacks`,
# status.json (see templates/README.md, plus "kinematics": "finite"; the *_s timers of this deck are
# wall-clock seconds).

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
HULL_FILE = "hull_planes.txt"            # hull planes of the indenter, mm (format: templates/README.md)
HULL_PLANES = {% if hull_planes %}True{% else %}False{% endif %}                     # press the smoothed hull planes instead of the height field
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
SHIFT_MAX = 10.0                         # largest tangent shift μ (A + μ·|diag A|)


def log(*a):
    if RANK == 0:
        print(*a, flush=True)


TIMERS = {"mesh_load_s": 0.0, "jit_s": 0.0, "assembly_s": 0.0, "solve_s": 0.0, "return_map_s": 0.0,
          "failed_steps_s": 0.0}
COUNTS = {"newton_its_total": 0, "cutbacks_total": 0, "tangent_assemblies": 0, "line_search_evals": 0, "inversions": 0,
          "capped_corrections": 0, "residual_backtracks": 0, "tangent_shifts": 0}


def write_status(status, reason, n_steps_done, extra):
    """status.json (contract: templates/README.md), written atomically by rank 0."""
    if RANK != 0:
        return
    s = {"status": status, "reason": reason, "label": LABEL, "backend": "dolfinx", "kinematics": "finite",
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


def height_p1_grad(hf, x, y):
    """The P1 interpolant of height_p1 with its gradient (∂H/∂x, ∂H/∂y), constant per triangle;
    MISS and a zero gradient outside the grid."""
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
    low = tx >= ty
    v = np.where(low, h00 + tx * (h10 - h00) + ty * (h11 - h10), h00 + ty * (h01 - h00) + tx * (h11 - h01))
    gx = np.where(low, h10 - h00, h11 - h01) / dx
    gy = np.where(low, h11 - h10, h01 - h00) / dy
    return np.where(inside, v, MISS), np.where(inside, gx, 0.0), np.where(inside, gy, 0.0)


def read_hull_planes(path):
    """Header `m eps_mm`, then m lines `a b c_mm`: H = max_i (a_i·x + b_i·y + c_i). Returns
    (planes (m, 3), ε)."""
    with open(path) as f:
        tok = f.read().split()
    m, eps = int(tok[0]), float(tok[1])
    planes = np.array([float(t) for t in tok[2:2 + 3 * m]]).reshape(m, 3)
    if planes.shape[0] != m or not eps > 0:
        raise ValueError(f"{path}: expected {m} planes and a positive smoothing length")
    return planes, eps


def height_hull_grad(planes, eps, x, y):
    """H_ε = ε·ln Σ exp(plane_i/ε) (≥ the largest plane, ≤ it + ε·ln m) and its gradient, the
    softmax-weighted plane slopes."""
    z = planes[:, 0] * x[..., None] + planes[:, 1] * y[..., None] + planes[:, 2]
    zm = z.max(axis=-1, keepdims=True)
    e = np.exp((z - zm) / eps)
    s = e.sum(axis=-1, keepdims=True)
    w = e / s
    return zm[..., 0] + eps * np.log(s[..., 0]), (w * planes[:, 0]).sum(-1), (w * planes[:, 1]).sum(-1)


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
Q9e = ufl.VectorElement("Quadrature", cell, degree=QUAD_DEG, dim=9, quad_scheme="default")
Q81e = ufl.VectorElement("Quadrature", cell, degree=QUAD_DEG, dim=81, quad_scheme="default")
Q9 = fem.FunctionSpace(mesh, Q9e)
Q81 = fem.FunctionSpace(mesh, Q81e)
dxq = ufl.Measure("dx", domain=mesh,
                  metadata={"quadrature_degree": QUAD_DEG, "quadrature_scheme": "default"})
Xq, _wq = basix.make_quadrature(basix.CellType.tetrahedron, QUAD_DEG)
NQ = Xq.shape[0]
n_cells = mesh.topology.index_map(tdim).size_local + mesh.topology.index_map(tdim).num_ghosts
cells_all = np.arange(n_cells, dtype=np.int32)
q9_dofs = Q9.dofmap.list.array.reshape(n_cells, NQ)   # block dofs, cell × point
q81_dofs = Q81.dofmap.list.array.reshape(n_cells, NQ)

n_dofs_global = V.dofmap.index_map.size_global * V.dofmap.index_map_bs
log(f"mesh: {mesh.topology.index_map(tdim).size_global} tets, {n_dofs_global} dofs, "
    f"z in [{z_bot:g}, {z_top:g}], {COMM.size} rank(s), finite strain")

# Dirichlet: fixed base
base_facets = dolfinx.mesh.locate_entities_boundary(mesh, tdim - 1, lambda x: np.abs(x[2] - z_bot) < tol_geo)
base_dofs = fem.locate_dofs_topological(V, tdim - 1, base_facets)
bc = fem.dirichletbc(np.zeros(3, dtype=PETSc.ScalarType), base_dofs, V)

# ---------------------------------------------------------------- material
MU = E / (2 * (1 + NU))
LAM = E * NU / ((1 + NU) * (1 - 2 * NU))
FD_STEP = 1e-7                           # forward-difference step of the tangent dP/dF
EYE = np.eye(3)


RETURN_MAP_C = "finite_return.c"        # the return map in C, written next to this deck by tribo


def load_return_map():
    """Compiles finite_return.c with cffi (the C compiler that dolfinx's form JIT needs) into
    ./_return_map on rank 0 and loads it on every rank. Returns (ffi, lib)."""
    import importlib.util
    import cffi
    ffi = cffi.FFI()
    ffi.cdef("double finite_return_all(int n, const double *F, const double *cpn, const double *pn, "
             "double *P, double *cp, double *p, double *A, int tangent, int law, double lam, "
             "double mu, double sigma0, double hard_b, double hard_n, double fd);")
    with open(RETURN_MAP_C) as f:
        ffi.set_source("_tribo_return_map", f.read(), extra_compile_args=["-O2"], libraries=["m"])
    path, err = None, ""
    if RANK == 0:
        try:
            path = ffi.compile(tmpdir=os.path.abspath("_return_map"))
        except Exception as e:                         # noqa: BLE001 (reported below)
            err = str(e)
    path, err = COMM.bcast((path, err), root=0)
    if path is None:
        msg = (f"job {LABEL}: could not compile the return map {RETURN_MAP_C} with the C compiler "
               f"({err}); install gcc (apt-get install build-essential) and rerun")
        write_status("failed", msg, 0, {})
        log("failed: " + msg)
        raise SystemExit(1)
    spec = importlib.util.spec_from_file_location("_tribo_return_map", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.ffi, mod.lib


_t = time.time()
RM_FFI, RM_LIB = load_return_map()
TIMERS["jit_s"] += time.time() - _t


def return_map(Fm, cpinv_n, p_n, with_tangent):
    """P, the trial state (Cp⁻¹, ε_p), min det F and, if asked, the symmetrised forward-difference
    tangent dP/dF (..., 9, 9) (row-major indices (iJ), (kL)), at every point of Fm (..., 3, 3)
    from the committed Cp⁻¹ and ε_p (finite_return.c). Where det F ≤ 0 the outputs are not valid
    (the caller checks min det F)."""
    shape = Fm.shape[:-2]
    n = int(np.prod(shape))
    Fc = np.ascontiguousarray(Fm, dtype=np.float64).reshape(n, 9)
    cpn = np.ascontiguousarray(cpinv_n, dtype=np.float64).reshape(n, 9)
    pn = np.ascontiguousarray(p_n, dtype=np.float64).reshape(n)
    P = np.zeros((n, 9))
    cp = cpn.copy()
    p_new = pn.copy()
    A = np.empty((n if with_tangent else 1, 81))

    def buf(a):
        return RM_FFI.from_buffer("double[]", a)
    jmin = RM_LIB.finite_return_all(n, buf(Fc), buf(cpn), buf(pn), buf(P), buf(cp), buf(p_new), buf(A),
                                    int(with_tangent), LAW, LAM, MU, float(SIGMA0), float(HARD_B),
                                    float(HARD_N), FD_STEP)
    Atan = A.reshape(shape + (9, 9)) if with_tangent else None
    return P.reshape(shape + (3, 3)), cp.reshape(shape + (3, 3)), p_new.reshape(shape), float(jmin), Atan


# ---------------------------------------------------------------- forms
u = fem.Function(V, name="u")
du = fem.Function(V)
v = ufl.TestFunction(V)
w = ufl.TrialFunction(V)
P_q = fem.Function(Q9)
A_q = fem.Function(Q81)


def vec9(t):
    return ufl.as_vector([t[i, j] for i in range(3) for j in range(3)])


A_ufl = ufl.as_matrix([[A_q[9 * i + j] for j in range(9)] for i in range(9)])
_t = time.time()
form_R = fem.form(ufl.dot(P_q, vec9(ufl.grad(v))) * dxq)
form_K = fem.form(ufl.dot(ufl.dot(A_ufl, vec9(ufl.grad(w))), vec9(ufl.grad(v))) * dxq)
grad_expr = fem.Expression(ufl.grad(u), Xq)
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

# plastic state at the quadrature points (cell × point × ...), committed values
cpinv_c = np.broadcast_to(EYE, (n_cells, NQ, 3, 3)).copy()
p_c = np.zeros((n_cells, NQ))


def put_quadrature(fun, dofs, values):
    """Write (cell, point, comp) values into a quadrature Function through its dofmap."""
    bs = values.shape[-1]
    arr = fun.x.array
    idx = (dofs[..., None] * bs + np.arange(bs)).reshape(-1)
    arr[idx] = values.reshape(-1)


# ---------------------------------------------------------------- contact on the top facets
hf = read_height_field(HEIGHT_FILE)
if HULL_PLANES:
    HULL, HULL_EPS = read_hull_planes(HULL_FILE)


def indenter(x, y):
    """Indenter height H and (∂H/∂x, ∂H/∂y) at the current contact-point positions."""
    if HULL_PLANES:
        return height_hull_grad(HULL, HULL_EPS, x, y)
    return height_p1_grad(hf, x, y)


K_PEN = PENALTY_FACTOR * E / H_FINE                   # penalty at the first contact point


def penalty_at(x, y):
    """k = PENALTY_FACTOR·E/h with h the graded element size of block.geo at the reference (x, y):
    the same stiffness relative to every element in contact, so that the large elements at the edge
    of a wide contact are not over-penalised (which makes the active set chatter and Newton slow)."""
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

c_dofs, c_N, c_w, c_X = [], [], [], []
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
    # exact P2 trace: interpolating quadratic through the 6 facet nodes (centred, scaled monomials)
    nod = dof_xyz[cd][:, :2]
    ctr = nod.mean(axis=0)
    sc = max(np.ptp(nod[:, 0]), np.ptp(nod[:, 1]))

    def mono(p):
        X = (p[:, 0] - ctr[0]) / sc
        Y = (p[:, 1] - ctr[1]) / sc
        return np.stack([np.ones_like(X), X, Y, X * X, X * Y, Y * Y], axis=1)
    c_N.append(mono(qp) @ np.linalg.inv(mono(nod)))
    c_X.append(qp)
n_cf = len(c_dofs)
c_dofs = np.array(c_dofs, dtype=np.int32).reshape(n_cf, 6)
c_xyz = c_dofs[..., None] * 3 + np.arange(3)          # local (unrolled) indices of u_x, u_y, u_z
c_N = np.array(c_N).reshape(n_cf, NQF, 6)
c_w = np.array(c_w).reshape(n_cf, NQF)
c_X = np.array(c_X).reshape(n_cf, NQF, 2)               # reference x, y of the contact points
c_k = penalty_at(c_X[..., 0], c_X[..., 1])             # penalty at each contact point, N/mm³
top_area = COMM.allreduce(c_w.sum(), op=MPI.SUM)
log(f"contact: {COMM.allreduce(n_cf, op=MPI.SUM)} top facets × {NQF} points, area {top_area:g} mm², "
    f"k = {K_PEN:g} N/mm³ at the first contact point, indenter "
    f"{'%d hull planes, eps = %g mm' % (len(HULL), HULL_EPS) if HULL_PLANES else 'P1 height field'}")


def contact_eval(u_local, d):
    """Gap on the deformed surface at the facet quadrature points: g = H(X + u_x, Y + u_y) − d − u_z.
    Returns (pressure, active mask, c = (−∂H/∂x, −∂H/∂y, 1) per point)."""
    uq = np.einsum("fqj,fjc->fqc", c_N, u_local[c_xyz])
    H, hx, hy = indenter(c_X[..., 0] + uq[..., 0], c_X[..., 1] + uq[..., 1])
    g = H - d - uq[..., 2]
    act = g < 0
    cvec = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
    return np.where(act, -c_k * g, 0.0), act, cvec


def contact_totals(u_local, d):
    """(force N, area mm²), summed over the ranks."""
    p, act, _ = contact_eval(u_local, d)
    return (COMM.allreduce(float((c_w * p).sum()), op=MPI.SUM),
            COMM.allreduce(float((c_w * act).sum()), op=MPI.SUM))


# ---------------------------------------------------------------- residual and tangent
fcv = b.duplicate()                                   # contact nodal forces (ghosted like b)
J_MIN = [1.0]                                         # smallest det F of the last evaluation


def state_trial(with_tangent=False):
    """Return map at the current u (not committed); writes P (and dP/dF) into the quadrature
    Functions. Returns the trial state (Cp⁻¹, ε_p), or None if det F ≤ 0 somewhere (inversion)."""
    t0 = time.time()
    u.x.scatter_forward()
    Fm = grad_expr.eval(cells_all).reshape(n_cells, NQ, 3, 3) + EYE
    P, cpinv, p_new, jmin, Atan = return_map(Fm, cpinv_c, p_c, with_tangent)
    J_MIN[0] = COMM.allreduce(jmin, op=MPI.MIN)
    TIMERS["return_map_s"] += time.time() - t0
    if not J_MIN[0] > 0 or not np.all(np.isfinite(P)):
        return None
    put_quadrature(P_q, q9_dofs, P.reshape(n_cells, NQ, 9))
    if with_tangent:
        put_quadrature(A_q, q81_dofs, Atan.reshape(n_cells, NQ, 81))
    return cpinv, p_new


def residual(d, with_tangent=False):
    """Assembles R(u; d) into b (Dirichlet rows zero). Returns (‖R‖, ‖f_contact‖, trial state);
    f_contact, the vector of contact nodal forces, is the scale of the residual. An inverted element
    gives ‖R‖ = inf (the attempt fails and the step is cut)."""
    st = state_trial(with_tangent)
    if st is None:
        return math.inf, 1.0, None
    t0 = time.time()
    with b.localForm() as bl:
        bl.set(0.0)
    fpetsc.assemble_vector(b, form_R)
    p, _, cvec = contact_eval(u.x.array, d)
    fc = np.zeros_like(u.x.array)
    np.add.at(fc, c_xyz, np.einsum("fqj,fq,fqc->fjc", c_N, c_w * p, cvec))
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
    """Tangent: volume form with the per-point dP/dF + penalty contact k·c·cᵀ by hand on the
    facets with active points. Returns False on an inverted element."""
    if state_trial(with_tangent=True) is None:
        return False
    t0 = time.time()
    A.zeroEntries()
    fpetsc.assemble_matrix(A, form_K, bcs=[bc])
    A.assemble(PETSc.Mat.AssemblyType.FLUSH)          # bc diagonal was inserted; contact adds
    _, act, cvec = contact_eval(u.x.array, d)
    kw = c_k * c_w * act
    for f in np.nonzero(act.any(axis=1))[0]:
        Ke = np.einsum("qi,q,qa,qj,qb->iajb", c_N[f], kw[f], cvec[f], c_N[f], cvec[f]).reshape(18, 18)
        rows = c_xyz[f].reshape(-1).astype(np.int32)
        A.setValuesLocal(rows, rows, Ke, addv=PETSc.InsertMode.ADD_VALUES)
    A.assemble()
    TIMERS["assembly_s"] += time.time() - t0
    t0 = time.time()
    shift_to_positive_definite()
    TIMERS["solve_s"] += time.time() - t0
    return True


def shift_to_positive_definite():
    """Factorises A; while the factorisation has negative pivots (an iterate far from
    equilibrium), A ← A₀ + μ·|diag A₀| with μ = 10⁻⁴, 10⁻³, … ≤ SHIFT_MAX."""
    ksp.setOperators(A)
    ksp.setUp()
    if ksp.getPC().getFactorMatrix().getMumpsInfog(12) == 0:
        return
    diag = A.getDiagonal()
    mu = 1e-4
    while mu <= SHIFT_MAX:
        shifted = diag.copy()
        shifted.abs()
        shifted.scale(mu)
        shifted.axpy(1.0, diag)
        A.setDiagonal(shifted)
        A.assemble()
        ksp.setOperators(A)
        ksp.setUp()
        COUNTS["tangent_shifts"] += 1
        if ksp.getPC().getFactorMatrix().getMumpsInfog(12) == 0:
            return
        mu *= 10.0


def converged(rn, fcn):
    """‖R‖ ≤ rtol·‖f_c‖ (as the FreeFEM deck, with the same floor 1e-12 N when nothing touches)."""
    return math.isfinite(rn) and rn <= NEWTON_RTOL * max(fcn, 1e-12)


def newton(d, step_mm):
    """Solves R(u; d) = 0 from the current u (the predictor), as the small-strain deck does: the
    tangent is reassembled on the first iteration of an attempt and whenever ‖R‖ fell by less
    than REUSE in the last iteration (otherwise the factorisation is reused); line search on the
    incremental energy, s(α) = −du·R(u + α·du): α = 1 unless s(1) < −s(0)/4, else regula falsi
    towards s = 0; a trial with an inverted element is halved back towards u (up to 8 times).
    A correction is first capped at |du|max ≤ max(step_mm, H_FINE) and halved (up to 6 times)
    while it would more than double ‖R‖.
    Returns (converged, iterations, trial plastic state at the solution, last ‖R‖, ‖f_c‖)."""
    rn, fcn, st = residual(d)
    rprev = rn
    its, fresh = 0, False
    while not converged(rn, fcn):
        if its >= MAX_NEWTON_ITS or not math.isfinite(rn):
            return False, its, st, rn, fcn
        its += 1
        if not fresh or rn > REUSE * rprev:
            if not tangent(d):
                return False, its, st, math.inf, fcn
            fresh = True
            COUNTS["tangent_assemblies"] += 1
        # tangent() overwrote P_q with the same state: b still holds −R at u after this scale
        t0 = time.time()
        b.scale(-1.0)
        ksp.solve(b, du.vector)
        TIMERS["solve_s"] += time.time() - t0
        if ksp.getConvergedReason() < 0:
            return False, its, st, rn, fcn
        du.x.scatter_forward()
        s0 = du.vector.dot(b)                          # b = −R here
        u0 = u.x.array.copy()
        du_max = COMM.allreduce(float(np.abs(du.x.array).max()), op=MPI.MAX)
        cap = max(step_mm, H_FINE)
        alpha = min(1.0, cap / du_max) if du_max > 0 else 1.0
        if alpha < 1.0:
            COUNTS["capped_corrections"] += 1
        for _inv in range(9):
            u.x.array[:] = u0 + alpha * du.x.array
            rn_new, fcn_new, st_new = residual(d)
            if st_new is not None:
                break
            COUNTS["inversions"] += 1
            alpha *= 0.5
        for _bt in range(6):                           # no jump of ‖R‖ by more than 2×
            if st_new is None or rn_new <= 2.0 * rn:
                break
            alpha *= 0.5
            u.x.array[:] = u0 + alpha * du.x.array
            rn_new, fcn_new, st_new = residual(d)
            COUNTS["residual_backtracks"] += 1
        if st_new is None:
            u.x.array[:] = u0
            return False, its, st, math.inf, fcn
        s_hi = -du.vector.dot(b)
        if alpha == 1.0 and s0 > 0 and s_hi < -0.25 * s0:
            a_lo, s_lo, a_hi = 0.0, s0, 1.0
            for _ls in range(5):
                alpha = a_lo + (a_hi - a_lo) * s_lo / (s_lo - s_hi)
                alpha = max(a_lo + 0.05 * (a_hi - a_lo), min(alpha, a_hi - 0.05 * (a_hi - a_lo)))
                u.x.array[:] = u0 + alpha * du.x.array
                rn_a, fcn_a, st_a = residual(d)
                COUNTS["line_search_evals"] += 1
                if st_a is None:
                    a_hi = alpha
                    continue
                rn_new, fcn_new, st_new = rn_a, fcn_a, st_a
                s_a = -du.vector.dot(b)
                if abs(s_a) <= 0.25 * s0:
                    break
                if s_a > 0:
                    a_lo, s_lo = alpha, s_a
                else:
                    a_hi, s_hi = alpha, s_a
            if st_a is None:                           # last trial inverted: back to the best valid one
                u.x.array[:] = u0 + a_lo * du.x.array
                rn_new, fcn_new, st_new = residual(d)
                if st_new is None:
                    u.x.array[:] = u0
                    return False, its, st, math.inf, fcn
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
        ok, its, st, rn, fcn = newton(d_new, d_try)
        COUNTS["newton_its_total"] += its
        if ok:
            break
        TIMERS["failed_steps_s"] += time.time() - t_try
        cuts += 1
        dd = 0.5 * d_try
        inverted = not math.isfinite(rn) and not J_MIN[0] > 0
        log(f"  cut back: d = {d_new:.6g} mm, ‖R‖ = {rn:.3g} vs {NEWTON_RTOL:g}·{fcn:.3g}"
            f"{' (element inversion, min det F = %.3g)' % J_MIN[0] if inverted else ''}; "
            f"new increment {dd:.4g} mm")
        if dd < dd_min and cuts <= MAX_CUTBACKS:
            failed = True
            fail_msg = (f"job {LABEL}: step {step + 1} at d = {d_new:.6g} mm: stalled, the depth "
                        f"increment fell to {dd:.3g} mm, below {dd_min:.3g} mm (the first increment "
                        f"halved {MAX_CUTBACKS} times); residual {rn:.4g} > {NEWTON_RTOL:g} x {fcn:.4g}")
            break
        if cuts > MAX_CUTBACKS:
            failed = True
            if inverted:
                fail_msg = (f"job {LABEL}: step {step + 1} at d = {d_new:.6g} mm: element inversion "
                            f"(det F = {J_MIN[0]:.3g} <= 0 at a quadrature point) after {MAX_CUTBACKS} "
                            f"halvings; the indenter is too sharp for this mesh (refine h_fine or "
                            f"lower the depth limit)")
            else:
                fail_msg = (f"job {LABEL}: step {step + 1} at d = {d_new:.6g} mm: residual {rn:.4g} > "
                            f"{NEWTON_RTOL:g} x {fcn:.4g} after {MAX_CUTBACKS} halvings")
            break
    if failed:
        break
    cpinv_c[:], p_c[:] = st                           # commit the plastic state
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
