"""Membrane spring kernels: energies and forces of Eqs. 1, 2, 4 and 11.

Topology: the membrane particles of all rings are listed in ``idx`` (indices into the
particle arrays ``x``, ``y``), ring ``r`` owning ``idx[ring_ptr[r]:ring_ptr[r+1]]`` in
counter-clockwise order, closed (the last node connects back to the first).

Every kernel *adds* its forces into ``fx``, ``fy`` (so terms can be summed into one
buffer) and returns the energy, summed over rings.

- Eq. 1, stretch: ``E_l = k_l/2 * sum_l ((l - l0)/l0)**2`` over the segments.
- Eq. 2, bending: ``E_b = k_b/2 * sum_i tan(theta_i/2)**2`` over the nodes, theta_i the
  turning angle between the segments meeting at node i.  With ``c = cos(theta)``,
  ``tan(theta/2)**2 = (1 - c)/(1 + c)``, which needs no ``atan2`` and whose gradient is
  ``dE/dc = -k_b/(1 + c)**2`` (diverging as the element folds, theta -> pi).
- Eq. 11, area penalty: ``Gamma_s = k_s/2 * ((s - s0)/s0)**2`` with the shoelace area s.
- Eq. 4 / 10: ``F_i = -dE/dr_i``, written out analytically.

Units (2D, unit depth): k in N·m, forces in N, lengths in m, area in m².
"""

from __future__ import annotations

import numpy as np

from ._jit import njit


@njit
def stretch_forces(x, y, idx, ring_ptr, l0, k_l, fx, fy):
    """Eq. 1: add stretch-spring forces; return E_l (N·m)."""
    energy = 0.0
    c = k_l / (l0 * l0)
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        for k in range(n):
            i = idx[a0 + k]
            j = idx[a0 + (k + 1) % n]
            dx = x[j] - x[i]
            dy = y[j] - y[i]
            ell = np.sqrt(dx * dx + dy * dy)
            strain = (ell - l0) / l0
            energy += 0.5 * k_l * strain * strain
            # dE/dl = k_l (l - l0) / l0**2, pulling i toward j when stretched
            g = c * (ell - l0) / ell
            fx[i] += g * dx
            fy[i] += g * dy
            fx[j] -= g * dx
            fy[j] -= g * dy
    return energy


@njit
def bending_forces(x, y, idx, ring_ptr, k_b, fx, fy):
    """Eq. 2: add bending-spring forces; return E_b (N·m)."""
    energy = 0.0
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        for k in range(n):
            p = idx[a0 + (k - 1) % n]
            i = idx[a0 + k]
            q = idx[a0 + (k + 1) % n]
            ax = x[i] - x[p]
            ay = y[i] - y[p]
            bx = x[q] - x[i]
            by = y[q] - y[i]
            la = np.sqrt(ax * ax + ay * ay)
            lb = np.sqrt(bx * bx + by * by)
            inv = 1.0 / (la * lb)
            cth = (ax * bx + ay * by) * inv
            energy += 0.5 * k_b * (1.0 - cth) / (1.0 + cth)
            dedc = -k_b / ((1.0 + cth) * (1.0 + cth))
            # dc/da and dc/db
            gax = bx * inv - cth * ax / (la * la)
            gay = by * inv - cth * ay / (la * la)
            gbx = ax * inv - cth * bx / (lb * lb)
            gby = ay * inv - cth * by / (lb * lb)
            # a = r_i - r_p, b = r_q - r_i ; F = -dE/dc * dc/dr
            fx[p] += dedc * gax
            fy[p] += dedc * gay
            fx[i] -= dedc * (gax - gbx)
            fy[i] -= dedc * (gay - gby)
            fx[q] -= dedc * gbx
            fy[q] -= dedc * gby
    return energy


@njit
def ring_areas(x, y, idx, ring_ptr, out):
    """Shoelace area of each ring (m², positive counter-clockwise) into ``out``."""
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        s = 0.0
        for k in range(n):
            i = idx[a0 + k]
            j = idx[a0 + (k + 1) % n]
            s += x[i] * y[j] - x[j] * y[i]
        out[r] = 0.5 * s


@njit
def area_penalty_forces(x, y, idx, ring_ptr, s0, k_s, fx, fy):
    """Eq. 11: add area-penalty forces; return Gamma_s (N·m), summed over rings."""
    energy = 0.0
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        s = 0.0
        for k in range(n):
            i = idx[a0 + k]
            j = idx[a0 + (k + 1) % n]
            s += x[i] * y[j] - x[j] * y[i]
        s *= 0.5
        rel = (s - s0) / s0
        energy += 0.5 * k_s * rel * rel
        dgds = k_s * rel / s0
        for k in range(n):
            p = idx[a0 + (k - 1) % n]
            i = idx[a0 + k]
            q = idx[a0 + (k + 1) % n]
            # ds/dx_i = (y_q - y_p)/2, ds/dy_i = (x_p - x_q)/2
            fx[i] -= dgds * 0.5 * (y[q] - y[p])
            fy[i] -= dgds * 0.5 * (x[p] - x[q])
    return energy


@njit
def segment_lengths(x, y, idx, ring_ptr, out):
    """Length of the segment from node k to node k+1 of its ring, into ``out[k]`` (m)."""
    for r in range(ring_ptr.shape[0] - 1):
        a0 = ring_ptr[r]
        n = ring_ptr[r + 1] - a0
        for k in range(n):
            i = idx[a0 + k]
            j = idx[a0 + (k + 1) % n]
            out[a0 + k] = np.sqrt((x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2)


@njit
def relax_dynamics(x, y, idx, ring_ptr, l0, k_l, k_b, s0, k_s, mass, damping, dt,
                   force_stop, max_steps, check_every, energy_out, fres_out):
    """Eq. 9, ``m r'' + gamma r' = F``, by an integrating-factor (exponential) Euler scheme.

    Per step: ``v <- v*exp(-dt/tau) + (1 - exp(-dt/tau)) * F/gamma`` with tau = m/gamma
    (exact for constant F over the step), then ``r <- r + dt*v``.  For dt >> tau it reduces
    to the overdamped limit, stable for dt < 2*gamma/K_max.

    Every ``check_every`` steps the total energy and max |F_i| are recorded into
    ``energy_out``/``fres_out`` (their length bounds the number of records); the loop
    stops once max |F_i| < ``force_stop``.  Returns (steps taken, records written).
    """
    n = x.shape[0]
    vx = np.zeros(n)
    vy = np.zeros(n)
    fx = np.zeros(n)
    fy = np.zeros(n)
    tau = mass / damping
    decay = np.exp(-dt / tau)
    gain = (1.0 - decay) / damping
    rec = 0
    step = 0
    while step < max_steps:
        fx[:] = 0.0
        fy[:] = 0.0
        e = stretch_forces(x, y, idx, ring_ptr, l0, k_l, fx, fy)
        e += bending_forces(x, y, idx, ring_ptr, k_b, fx, fy)
        e += area_penalty_forces(x, y, idx, ring_ptr, s0, k_s, fx, fy)
        if step % check_every == 0:
            fmax = 0.0
            for i in range(n):
                f = np.sqrt(fx[i] * fx[i] + fy[i] * fy[i])
                if f > fmax:
                    fmax = f
            if rec < energy_out.shape[0]:
                energy_out[rec] = e
                fres_out[rec] = fmax
                rec += 1
            if fmax < force_stop or not np.isfinite(fmax):
                break
        for i in range(n):
            vx[i] = vx[i] * decay + gain * fx[i]
            vy[i] = vy[i] * decay + gain * fy[i]
            x[i] += dt * vx[i]
            y[i] += dt * vy[i]
        step += 1
    return step, rec


@njit
def ring_smooth(u, v, idx, ring_ptr):
    """u, v on the ring nodes ``idx`` (in ring order, rings by ``ring_ptr``), in place:
    the 1-2-1 average over each node and its two ring neighbours.

    Removes the node-to-node alternating mode exactly, keeps each ring's sum (its momentum)
    and changes a smooth mode of m waves on n nodes by the factor (1 + cos(2 pi m / n)) / 2.
    """
    for r in range(ring_ptr.shape[0] - 1):
        a, b = ring_ptr[r], ring_ptr[r + 1]
        n = b - a
        if n < 3:
            continue
        pu, pv = u[idx[b - 1]], v[idx[b - 1]]  # the previous node's value before smoothing
        fu, fv = u[idx[a]], v[idx[a]]  # the first node's, for the last node
        for k in range(a, b):
            i = idx[k]
            nu = fu if k == b - 1 else u[idx[k + 1]]
            nv = fv if k == b - 1 else v[idx[k + 1]]
            cu, cv = u[i], v[i]
            u[i] = 0.25 * (pu + 2.0 * cu + nu)
            v[i] = 0.25 * (pv + 2.0 * cv + nv)
            pu, pv = cu, cv


@njit
def ring_area_neutral(u, v, xm, ym, idx, ring_ptr):
    """u, v on the ring nodes ``idx``, in place: each ring's velocities less their component
    along the gradient of the ring's area, so that they leave the enclosed area unchanged
    to first order.  ``xm``, ``ym``: the node coordinates in ring order (unwrapped), aligned
    with ``idx``; dA/dx_k = (y_{k+1} - y_{k-1}) / 2, dA/dy_k = (x_{k-1} - x_{k+1}) / 2.
    """
    for r in range(ring_ptr.shape[0] - 1):
        a, b = ring_ptr[r], ring_ptr[r + 1]
        if b - a < 3:
            continue
        num, den = 0.0, 0.0
        for k in range(a, b):
            kp = k + 1 if k + 1 < b else a
            km = k - 1 if k > a else b - 1
            gx = 0.5 * (ym[kp] - ym[km])
            gy = 0.5 * (xm[km] - xm[kp])
            num += gx * u[idx[k]] + gy * v[idx[k]]
            den += gx * gx + gy * gy
        if den <= 0.0:
            continue
        lam = num / den
        for k in range(a, b):
            kp = k + 1 if k + 1 < b else a
            km = k - 1 if k > a else b - 1
            u[idx[k]] -= lam * 0.5 * (ym[kp] - ym[km])
            v[idx[k]] -= lam * 0.5 * (xm[km] - xm[kp])
