"""Shampine and Gordon's STEP and INTRP (Computer Solution of Ordinary Differential Equations,
1975; the Fortran of the codes DE/STEP/INTRP as published, and SLATEC's DSTEPS of the same
algorithm), transliterated statement for statement into Python with NumPy for the loops
over the components: the reference that tests/test_adams.py compares odin's C Adams with.

Arrays are indexed from 1 as in the Fortran (element 0 unused); phi is (17, n). The sums of
squares of the norms are accumulated in the C code's order (four partial sums, over the
components four at a time, then added) and every ratio to wt is a product with 1/wt, as
STEP's block 2 writes it (the C code does so everywhere), so that a comparison decided at
the rounding level (keep the step or double it) is decided alike on both sides. The driver
``run`` is DE's with the conventions odin's C code documents (odin/csrc/adams.c): eps = 1,
weights wt = sqrt(n) (atol + rtol |y|) set before every step, segments with a restart at each
cut, the step limited to the distance to the cut (as DDEABM with TSTOP) and, within 4 u |t|
of it, the state extrapolated along f, the sample times by INTRP.
"""
import math

import numpy as np

U = np.finfo(float).eps / 2          # unit roundoff
TWOU, FOURU = 2 * U, 4 * U
TWO = [0.0] + [2.0 ** (i + 1) for i in range(13)]
GSTR = [0.0, 0.5, 0.0833, 0.0417, 0.0264, 0.0188, 0.0143, 0.0114, 0.00936, 0.00789, 0.00679,
        0.00592, 0.00524, 0.00468]


def _ss(v):
    """sum(v**2) in the C code's order: four lanes over the components four at a time, then
    the lanes added in turn."""
    q = np.zeros(-(-len(v) // 4) * 4)
    q[:len(v)] = v
    lanes = np.zeros(4)
    for row in (q * q).reshape(-1, 4):
        lanes = lanes + row
    total = 0.0
    for x in lanes:
        total += x
    return total


class Step:
    """The variables STEP keeps between calls."""

    def __init__(self, n):
        self.n = n
        self.phi = np.zeros((17, n))
        self.psi = np.zeros(14)
        self.alpha = np.zeros(14)
        self.beta = np.zeros(14)
        self.sig = np.zeros(15)
        self.v = np.zeros(14)
        self.w = np.zeros(15)
        self.g = np.zeros(15)
        self.start = True
        self.h = self.hold = 0.0
        self.k = self.kold = self.ns = 0
        self.phase1 = self.nornd = True
        self.eps = 1.0
        self.x = 0.0
        self.y = None
        self.yp = None

    def step(self, f, wt, min_step):
        """One call of STEP; False when it crashed (the step below min_step)."""
        phi, psi, alpha, beta, sig, v, w, g = (self.phi, self.psi, self.alpha, self.beta,
                                               self.sig, self.v, self.w, self.g)
        y, eps = self.y, self.eps
        # block 0
        p5eps = 0.5 * eps
        iwt = 1.0 / wt
        rnd = TWOU * math.sqrt(_ss(y * iwt))
        if p5eps < rnd:
            raise ValueError("tolerance below the rounding level")
        g[1], g[2], sig[1] = 1.0, 0.5, 1.0
        if self.start:
            phi[1] = self.yp
            phi[2] = 0.0
            total = math.sqrt(_ss(self.yp * iwt))
            absh = abs(self.h)
            if eps < 16.0 * total * self.h * self.h:
                absh = 0.25 * math.sqrt(eps / total)
            self.h = max(absh, min_step)
            self.hold, self.k, self.kold = 0.0, 1, 0
            self.start, self.phase1, self.nornd = False, True, True
            if p5eps <= 100.0 * rnd:
                self.nornd = False
                phi[15] = 0.0
        ifail = 0
        while True:
            # block 1
            k, h = self.k, self.h
            kp1, kp2, km1, km2 = k + 1, k + 2, k - 1, k - 2
            if h != self.hold:
                self.ns = 0
            if self.ns <= self.kold:
                self.ns += 1
            ns = self.ns
            nsp1 = ns + 1
            if k >= ns:
                beta[ns] = 1.0
                alpha[ns] = 1.0 / ns
                temp1 = h * ns
                sig[nsp1] = 1.0
                for i in range(nsp1, k + 1):
                    temp2 = psi[i - 1]
                    psi[i - 1] = temp1
                    beta[i] = beta[i - 1] * psi[i - 1] / temp2
                    temp1 = temp2 + h
                    alpha[i] = h / temp1
                    sig[i + 1] = i * alpha[i] * sig[i]
                psi[k] = temp1
                if ns <= 1:
                    for iq in range(1, k + 1):
                        v[iq] = 1.0 / (iq * (iq + 1))
                        w[iq] = v[iq]
                else:
                    if k > self.kold:
                        v[k] = 1.0 / (k * kp1)
                        for j in range(1, ns - 1):
                            i = k - j
                            v[i] = v[i] - alpha[j + 1] * v[i + 1]
                    limit1 = kp1 - ns
                    for iq in range(1, limit1 + 1):
                        v[iq] = v[iq] - alpha[ns] * v[iq + 1]
                        w[iq] = v[iq]
                    g[nsp1] = w[1]
                for i in range(ns + 2, kp1 + 1):
                    limit2 = kp2 - i
                    for iq in range(1, limit2 + 1):
                        w[iq] = w[iq] - alpha[i - 1] * w[iq + 1]
                    g[i] = w[1]
            # block 2
            for i in range(nsp1, k + 1):
                phi[i] = beta[i] * phi[i]
            phi[kp2] = phi[kp1]
            phi[kp1] = 0.0
            p = np.zeros(self.n)
            for j in range(1, k + 1):
                i = kp1 - j
                p = p + g[i] * phi[i]
                phi[i] = phi[i] + phi[i + 1]
            if not self.nornd:
                tau = h * p - phi[15]
                p = y + tau
                phi[16] = (p - y) - tau
            else:
                p = y + h * p
            xold = self.x
            x = self.xend if self.to_end and h == self.h_end else self.x + h
            absh = abs(h)
            yp = f(x, p)
            temp4 = yp - phi[1]
            erkm2 = erkm1 = 0.0
            if km2 > 0:
                erkm2 = absh * sig[km1] * GSTR[km2] * math.sqrt(_ss((phi[km1] + temp4) * iwt))
            if km2 >= 0:
                erkm1 = absh * sig[k] * GSTR[km1] * math.sqrt(_ss((phi[k] + temp4) * iwt))
            temp5 = absh * math.sqrt(_ss(temp4 * iwt))
            err = temp5 * (g[k] - g[kp1])
            erk = temp5 * sig[kp1] * GSTR[k]
            knew = k
            if km2 > 0:
                if max(erkm1, erkm2) <= erk:
                    knew = km1
            elif km2 == 0:
                if erkm1 <= 0.5 * erk:
                    knew = km1
            if err <= eps:
                break
            # block 3
            self.phase1 = False
            for i in range(1, k + 1):
                phi[i] = (1.0 / beta[i]) * (phi[i] - phi[i + 1])
            for i in range(2, k + 1):
                psi[i - 1] = psi[i] - h
            ifail += 1
            temp2 = 0.5
            if ifail > 3 and p5eps < 0.25 * erk:
                temp2 = math.sqrt(p5eps / erk)
            if ifail >= 3:
                knew = 1
            self.h = temp2 * h
            self.k = knew
            self.ns = 0
            self.rejected += 1
            if abs(self.h) < min_step:
                return False
        # block 4
        self.kold, self.hold = k, h
        temp1 = h * g[kp1]
        if not self.nornd:
            rho = temp1 * (yp - phi[1]) - phi[16]
            ynew = p + rho
            phi[15] = (ynew - p) - rho
        else:
            ynew = p + temp1 * (yp - phi[1])
        yp = f(x, ynew)
        phi[kp1] = yp - phi[1]
        phi[kp2] = phi[kp1] - phi[kp2]
        for i in range(1, k + 1):
            phi[i] = phi[i] + phi[kp1]
        erkp1 = 0.0
        if knew == km1 or k == 12:
            self.phase1 = False
        knext = k
        if self.phase1:
            knext, erk = kp1, erkp1
        elif knew == km1:
            knext, erk = km1, erkm1
        elif kp1 <= ns:
            erkp1 = absh * GSTR[kp1] * math.sqrt(_ss(phi[kp2] * iwt))
            if k == 1:
                if not erkp1 >= 0.5 * erk:
                    knext, erk = kp1, erkp1
            elif erkm1 <= min(erk, erkp1):
                knext, erk = km1, erkm1
            elif not (erkp1 >= erk or k == 12):
                knext, erk = kp1, erkp1
        self.k = knext
        hnew = h + h
        if not self.phase1 and not p5eps >= erk * TWO[knext + 1]:
            hnew = h
            if not p5eps >= erk:
                r = (p5eps / erk) ** (1.0 / (knext + 1))
                hnew = max(absh * max(0.5, min(0.9, r)), min_step)
        self.h = hnew
        self.x, self.y, self.yp = x, ynew, yp
        return True

    def intrp(self, xout):
        """INTRP: the solution at xout from the last step."""
        hi = xout - self.x
        ki = self.kold + 1
        w = np.zeros(14)
        g = np.zeros(14)
        g[1] = 1.0
        for i in range(1, ki + 1):
            w[i] = 1.0 / i
        term = 0.0
        for j in range(2, ki + 1):
            psijm1 = self.psi[j - 1]
            gamma = (hi + term) / psijm1
            eta = hi / psijm1
            for i in range(1, ki + 2 - j):
                w[i] = gamma * w[i] - eta * w[i + 1]
            g[j] = w[1]
            term = psijm1
        yout = np.zeros(self.n)
        for j in range(1, ki + 1):
            i = ki + 1 - j
            yout = yout + g[i] * self.phi[i]
        return self.y + hi * yout


def run(f, x0, tseg, pseg, tout, rtol, atol):
    """(samples at tout, final state, accepted step sizes, rejected steps, orders) of DE with
    odin's conventions; f(t, x, p) -> dx/dt."""
    n = len(x0)
    s = Step(n)
    s.y = np.array(x0, float)
    s.rejected = 0
    out, hs, orders = [], [], []
    iout = 0
    for kseg in range(len(tseg) - 1):
        p = pseg[kseg]
        t, tb = float(tseg[kseg]), float(tseg[kseg + 1])

        def fk(tt, xx, p=p):
            return np.asarray(f(tt, xx, p), float)
        s.x = t
        s.yp = fk(t, s.y)
        s.start, s.h = True, tb - t
        while s.x < tb:
            t = s.x
            if tb - t <= FOURU * abs(t):
                s.y = s.y + (tb - t) * s.yp
                s.x = tb
                while iout < len(tout) and tout[iout] <= tb:
                    out.append(s.y.copy())
                    iout += 1
                break
            min_step = max(10 * (np.nextafter(t, np.inf) - t), FOURU * abs(t))
            s.to_end = False
            if s.h >= tb - t:
                s.h, s.to_end, s.h_end, s.xend = tb - t, True, tb - t, tb
            wt = math.sqrt(n) * (atol + rtol * np.abs(s.y))
            if not s.step(fk, wt, min_step):
                raise RuntimeError(f"step below the smallest at t = {t}")
            hs.append(s.hold)
            orders.append(s.kold)
            while iout < len(tout) and tout[iout] <= s.x:
                out.append(s.y.copy() if tout[iout] == s.x else s.intrp(tout[iout]))
                iout += 1
    return np.array(out), s.y, np.array(hs), s.rejected, np.array(orders)
