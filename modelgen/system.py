"""System assembly: the DAE of a whole grid from vectorized device functions.

The unknowns ``z = [device variables; bus voltages]`` and exogenous inputs ``u``
(set points such as T_m, V_ref, V_sup) obey the semi-explicit DAE

.. math::
    M\\,\\dot z = R(z, u),\\qquad M = \\mathrm{diag}(m),

where ``m`` holds each state's time-constant coefficient and 0 for algebraic
rows (device algebraic variables, zero-time-constant blocks and the network
current balance :math:`\\sum I_{dev} - Y V = 0`, two real rows per bus).  Rows
with ``m != 0`` are the differential equations ``f``; the others are ``g``.

For each device type one CasADi function evaluates the equations of a single
instance and is ``map``-ped over all instances; its exact sparse Jacobian is
scattered into one fixed global sparsity pattern (COO -> CSC positions computed
once), so evaluating ``R`` and ``dR/dz`` costs one call per device type.
Inputs of a device are bound by *name* to a global variable (``"V44.re"``,
``"G93.omega"``, ``"PSS93.Vs"``) or, if no variable has that name, to an
exogenous input of that name (the builder chooses the names by role and port,
:mod:`modelgen.build`).  Machines and their speeds are found through the roles and
ports of the device contract (:meth:`System.machine_ports`, :meth:`System.machine_speeds`),
never by name.
"""
from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp

from modelgen.device import DeviceModel, Role

__all__ = ["DeviceGroup", "System", "bus_var"]

log = logging.getLogger(__name__)


def bus_var(bus: int, part: str) -> str:
    """Global name of a bus voltage component: ``bus_var(44, "re") == "V44.re"``."""
    return f"V{int(bus)}.{part}"


@dataclass
class DeviceGroup:
    """All instances of one device model.

    ``labels``: instance names (``"G93"``); ``bus``: terminal bus numbers (for the
    current injection; 0 when the device injects nothing); ``params``: name ->
    numeric array (one value per instance); ``bindings``: per instance, input
    name -> global variable/input name.
    """

    model: type[DeviceModel]
    labels: list[str]
    bus: np.ndarray
    params: dict[str, np.ndarray]
    bindings: list[dict[str, str]]
    flags: dict[str, np.ndarray] = field(default_factory=dict)
    #: machines: each instance's share of its bus's power-flow generation (P share + j Q share;
    #: None: all of it, one machine per bus)
    gen_share: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.labels)

    def param_matrix(self) -> np.ndarray:
        names = [p.name for p in self.model.parameters]
        if not names:
            return np.zeros((0, self.n))
        return np.vstack([np.asarray(self.params[k], float).reshape(-1) for k in names])

    def flag_matrix(self) -> np.ndarray:
        names = self.model.limited_states
        if not names:
            return np.zeros((0, self.n))
        return np.vstack([self.flags[k] for k in names]).astype(float)


_FUNCTION_CACHE: dict[type, tuple[ca.Function, ca.Function, tuple]] = {}


def device_functions(model: type[DeviceModel]):
    """(residual function, Jacobian-nonzeros function, Jacobian pattern) of one instance.

    Functions: ``<name>_res(x, y, w, p, lim) -> (F, I)`` and
    ``<name>_jac(x, y, w, p, lim) -> nz`` where ``nz`` are the nonzeros of
    ``d[F; I]/d[x; y; w]`` in the order of the returned pattern ``(rows, cols)``.
    """
    if model in _FUNCTION_CACHE:
        return _FUNCTION_CACHE[model]
    (xs, ys, ws, ps, fs), (x, y, w, p, f) = model.symbols()
    rhs, res, inj = model.equations(x, y, w, p, f)
    missing = [n for n in model.names("states") if n not in rhs] + \
              [n for n in model.names("algebraics") if n not in res]
    if missing:
        raise ValueError(f"device {model.name}: no equation for variable(s) {missing}")
    F = ca.vertcat(*[rhs[n] for n in model.names("states")], *[res[n] for n in model.names("algebraics")])
    if inj is None:
        inj = (ca.SX(0), ca.SX(0))
    I = ca.vertcat(*inj)
    out = ca.vertcat(F, I)
    var = ca.vertcat(xs, ys, ws)
    J = ca.jacobian(out, var)
    rows, cols = J.sparsity().get_triplet()
    nz = ca.vertcat(*J.nonzeros()) if J.nnz() else ca.SX(0, 1)
    inames, onames = ["x", "y", "w", "p", "lim"], ["F", "I"]
    f_res = ca.Function(f"{model.name}_res", [xs, ys, ws, ps, fs], [F, I], inames, onames)
    f_jac = ca.Function(f"{model.name}_jac", [xs, ys, ws, ps, fs], [nz], inames, ["nz"])
    item = (f_res, f_jac, (np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64)))
    _FUNCTION_CACHE[model] = item
    return item


class System:
    """The assembled DAE of a grid (see the module docstring).

    Parameters
    ----------
    groups : list of DeviceGroup
    bus_numbers : array of int
        Network buses, in the order of ``ybus``.
    ybus : sparse complex matrix
        Network admittance (branches and bus shunts; loads are devices).
    """

    def __init__(self, groups: list[DeviceGroup], bus_numbers: np.ndarray, ybus: sp.spmatrix,
                 base_mva: float = 100.0, frequency_hz: float = 60.0, name: str = "system"):
        self.name = name
        self.base_mva = base_mva
        self.frequency_hz = frequency_hz
        self.groups = [g for g in groups if g.n > 0]
        self.bus_numbers = np.asarray(bus_numbers, dtype=np.int64)
        self.bus_pos = {int(b): i for i, b in enumerate(self.bus_numbers)}
        self.ybus = sp.csc_matrix(ybus)
        self._layout()
        self._bind()
        self._pattern()
        self.functions = {}
        self.set_compiled(None)

    # ------------------------------------------------------------------ layout
    def _layout(self) -> None:
        names: list[str] = []
        self.own_index: dict[int, np.ndarray] = {}
        for gi, g in enumerate(self.groups):
            own = g.model.names("states") + g.model.names("algebraics")
            base = len(names)
            idx = base + np.arange(g.n * len(own)).reshape(g.n, len(own))
            self.own_index[gi] = idx
            for lab in g.labels:
                names.extend(f"{lab}.{v}" for v in own)
        self.n_device = len(names)
        nb = len(self.bus_numbers)
        for b in self.bus_numbers:
            names.extend((bus_var(b, "re"), bus_var(b, "im")))
        self.z_names = names
        self.z_index = {n: i for i, n in enumerate(names)}
        if len(self.z_index) != len(names):
            dup = [n for n in names if names.count(n) > 1][0]
            raise ValueError(f"duplicate variable name {dup!r} (two devices with the same label?)")
        self.n_z = len(names)
        self.n_bus = nb

    def bus_rows(self, bus_numbers) -> tuple[np.ndarray, np.ndarray]:
        pos = np.array([self.bus_pos[int(b)] for b in np.atleast_1d(bus_numbers)], dtype=np.int64)
        return self.n_device + 2 * pos, self.n_device + 2 * pos + 1

    def _bind(self) -> None:
        u_names: list[str] = []
        u_index: dict[str, int] = {}
        self.w_index: dict[int, np.ndarray] = {}      # global index into [z; u]
        for gi, g in enumerate(self.groups):
            inputs = g.model.names("inputs")
            idx = np.zeros((g.n, len(inputs)), dtype=np.int64)
            for k, (lab, bind) in enumerate(zip(g.labels, g.bindings)):
                unknown = set(bind) - set(inputs)
                if unknown:
                    raise ValueError(f"{g.model.name} {lab}: unknown input(s) {sorted(unknown)}")
                for j, inp in enumerate(inputs):
                    if inp not in bind:
                        raise ValueError(f"{g.model.name} {lab}: input {inp!r} is not bound")
                    target = bind[inp]
                    if target in self.z_index:
                        idx[k, j] = self.z_index[target]
                    else:
                        if target not in u_index:
                            u_index[target] = len(u_names)
                            u_names.append(target)
                        idx[k, j] = self.n_z + u_index[target]
            self.w_index[gi] = idx
        self.u_names = u_names
        self.u_index = u_index
        self.n_u = len(u_names)

    def _pattern(self) -> None:
        """Global sparsity of dR/dz and dR/du; maps every local nonzero to its CSC slot."""
        rows_z, cols_z = [], []
        self._scatter = []
        for gi, g in enumerate(self.groups):
            _, _, (jr, jc) = device_functions(g.model)
            if g.model.injects:
                re, im = self.bus_rows(g.bus)
            else:
                re = im = np.full(g.n, -1)
            # global row of each local output row, per instance
            out_rows = np.hstack([self.own_index[gi], re[:, None], im[:, None]])
            in_cols = np.hstack([self.own_index[gi], self.w_index[gi]])
            gr = out_rows[:, jr]            # (n, nnz)
            gc = in_cols[:, jc]
            keep = gr >= 0
            self._scatter.append((gi, keep))
            rows_z.append(gr[keep])
            cols_z.append(gc[keep])
        # network -Y V in real form
        y = sp.coo_matrix(self.ybus)
        self._net_rc = (y.row.copy(), y.col.copy())
        r = self.n_device + 2 * y.row
        c = self.n_device + 2 * y.col
        G, B = y.data.real, y.data.imag
        net_rows = np.concatenate([r, r, r + 1, r + 1])
        net_cols = np.concatenate([c, c + 1, c, c + 1])
        self._net_vals = np.concatenate([-G, B, -B, -G])
        rows = np.concatenate(rows_z + [net_rows])
        cols = np.concatenate(cols_z + [net_cols])
        key = cols * self.n_z + rows
        ukey, inv = np.unique(key, return_inverse=True)
        ucols, urows = np.divmod(ukey, self.n_z)
        self._inv = inv
        self._n_local = sum(len(rz) for rz in rows_z)
        self._ukeys_rows, self._ukeys_cols = urows, ucols
        zmask = ucols < self.n_z
        self._zmask = zmask
        self._jz_indptr = np.searchsorted(ucols[zmask], np.arange(self.n_z + 1))
        self._jz_indices = urows[zmask]
        umask = ~zmask
        self._ju_indptr = np.searchsorted(ucols[umask] - self.n_z, np.arange(self.n_u + 1))
        self._ju_indices = urows[umask]

    def set_compiled(self, functions: dict | None) -> None:
        """Use ``functions[name] = (res_map, jac_map)`` (e.g. compiled) instead of the SX ones."""
        self._maps = {}
        for gi, g in enumerate(self.groups):
            if functions is not None and g.model.name in functions:
                fr, fj = functions[g.model.name]
            else:
                fr, fj, _ = device_functions(g.model)
            self._maps[gi] = (fr.map(g.n), fj.map(g.n))
        self.compiled = functions is not None

    def _group_inputs(self, gi: int, zu: np.ndarray):
        g = self.groups[gi]
        own = zu[self.own_index[gi]]                                   # (n, n_own)
        ns = len(g.model.states)
        return (own[:, :ns].T, own[:, ns:].T, zu[self.w_index[gi]].T, self._pmats[gi], g.flag_matrix())

    def refresh_parameters(self) -> None:
        """Re-read the numeric parameter arrays of the groups (after initialization)."""
        self._pmats = {gi: g.param_matrix() for gi, g in enumerate(self.groups)}
        self.mass = self._mass_vector()

    def _mass_vector(self) -> np.ndarray:
        m = np.zeros(self.n_z)
        for gi, g in enumerate(self.groups):
            states = g.model.names("states")
            if not states:
                continue
            p = {k: np.asarray(v, float) for k, v in g.params.items()}
            masses = g.model.mass(p)
            for j, s in enumerate(states):
                m[self.own_index[gi][:, j]] = np.broadcast_to(np.asarray(masses[s], float), (g.n,))
        return m

    def residual(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """R(z, u): device equations and network current balance."""
        zu = np.concatenate([z, u])
        R = np.zeros(self.n_z)
        inj = np.zeros(self.n_z)
        for gi, g in enumerate(self.groups):
            F, I = self._maps[gi][0](*self._group_inputs(gi, zu))
            R[self.own_index[gi]] = np.asarray(F).T
            if g.model.injects:
                re, im = self.bus_rows(g.bus)
                I = np.asarray(I)
                np.add.at(inj, re, I[0])
                np.add.at(inj, im, I[1])
        v = z[self.n_device:].reshape(-1, 2)
        yv = self.ybus @ (v[:, 0] + 1j * v[:, 1])
        net = inj[self.n_device:].reshape(-1, 2)
        net[:, 0] -= yv.real
        net[:, 1] -= yv.imag
        R[self.n_device:] = net.reshape(-1)
        return R

    def jacobian(self, z: np.ndarray, u: np.ndarray) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """(dR/dz, dR/du) as sparse CSC matrices with a fixed pattern."""
        zu = np.concatenate([z, u])
        vals = []
        for (gi, keep) in self._scatter:
            nz = np.asarray(self._maps[gi][1](*self._group_inputs(gi, zu)))   # (nnz, n)
            vals.append(nz.T[keep])
        vals.append(self._net_vals)
        data = np.bincount(self._inv, weights=np.concatenate(vals), minlength=len(self._zmask))
        jz = sp.csc_matrix((data[self._zmask], self._jz_indices, self._jz_indptr), shape=(self.n_z, self.n_z))
        ju = sp.csc_matrix((data[~self._zmask], self._ju_indices, self._ju_indptr), shape=(self.n_z, self.n_u))
        return jz, ju

    # ------------------------------------------------------------------- names
    @property
    def differential(self) -> np.ndarray:
        """Indices of z whose mass is nonzero (the states x of x' = f)."""
        return np.flatnonzero(self.mass != 0)

    @property
    def algebraic(self) -> np.ndarray:
        return np.flatnonzero(self.mass == 0)

    def group(self, model_name: str) -> DeviceGroup | None:
        for g in self.groups:
            if g.model.name == model_name:
                return g
        return None

    def groups_of(self, role: Role) -> list[tuple[int, DeviceGroup]]:
        """``(index, group)`` of every group whose model has ``role`` (in system order)."""
        return [(gi, g) for gi, g in enumerate(self.groups) if g.model.role is role]

    def port_variables(self, port: str, role: Role = Role.MACHINE) -> dict[str, str]:
        """Instance label -> global variable name of port ``port`` of every device of ``role``
        that gives it, e.g. ``port_variables("omega") == {"G1": "G1.omega", ...}``."""
        out: dict[str, str] = {}
        for _, g in self.groups_of(role):
            if port in g.model.gives:
                out.update({lab: f"{lab}.{g.model.gives[port]}" for lab in g.labels})
        return out

    def machine_speeds(self) -> dict[str, str]:
        """Machine label -> global name of its speed-deviation variable (port ``omega``)."""
        return self.port_variables("omega")

    def machine_ports(self) -> dict[str, tuple[str, str]]:
        """Global variable name -> ``(machine label, port)`` of every machine port variable
        (``"G93.omega" -> ("G93", "omega")``, ``"G93.delta" -> ("G93", "delta")``)."""
        out: dict[str, tuple[str, str]] = {}
        for _, g in self.groups_of(Role.MACHINE):
            for port, var in g.model.gives.items():
                out.update({f"{lab}.{var}": (lab, port) for lab in g.labels})
        return out

    def equation_hash(self) -> str:
        """Hash of the device equations (used to key compiled code)."""
        h = hashlib.sha256()
        for g in sorted(self.groups, key=lambda g: g.model.name):
            fr, fj, _ = device_functions(g.model)
            h.update(fr.serialize().encode() if isinstance(fr.serialize(), str) else fr.serialize())
            h.update(fj.serialize().encode() if isinstance(fj.serialize(), str) else fj.serialize())
        h.update(ca.__version__.encode())
        return h.hexdigest()[:16]
