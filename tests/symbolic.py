"""Helpers for the symbolic proofs: a total time derivative along given rates, a zero test that
reduces a difference to exactly 0, an exact counterexample for refutations, and (class Paper)
the design written independently from the paper."""
import sympy as sp


def D(expr, rates):
    """Total time derivative of expr along the vector field {coordinate symbol: rate}."""
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(lambda e: D(e, rates))
    return sum((sp.diff(expr, q) * f for q, f in rates.items()), sp.Integer(0))


def is_zero(expr):
    """True when expr reduces to exactly 0: expanded, sums of angles split, sin^2 = 1 - cos^2,
    one common denominator (trig_zero). Every proof of the suite closes this way; no general
    simplify is tried, so an identity that fails (a wrong implementation) fails in seconds.
    False only means "not shown zero": refutations use exact_counterexample instead."""
    expr = sp.sympify(expr)
    if isinstance(expr, sp.MatrixBase):
        return all(is_zero(e) for e in expr)
    e = sp.expand(expr)
    return e == 0 or trig_zero(e)


def expand_sin_cos(e):
    """expand_trig applied to sines and cosines only (sums of angles split); tanh(a + b) is
    left alone, so a saturation's argument stays one argument."""
    return e.replace(lambda x: isinstance(x, (sp.sin, sp.cos)), lambda x: sp.expand_trig(x))


def _pythagoras(e):
    """Replace every sin(a)**n, n >= 2, by (1 - cos(a)**2) sin(a)**(n - 2) and expand."""
    def is_sin_power(x):
        return x.is_Pow and isinstance(x.base, sp.sin) and x.exp.is_Integer and x.exp >= 2

    while True:
        new = sp.expand(e.replace(is_sin_power, lambda x: (1 - sp.cos(x.base.args[0])**2)
                                  * sp.sin(x.base.args[0])**(x.exp - 2)))
        if new == e:
            return e
        e = new


def trig_zero(expr, sub=None):
    """True when expr is exactly 0 as a polynomial in sines and cosines: sums of angles are
    expanded, sin^2 = 1 - cos^2 applied, fractions brought over one denominator. ``sub``
    (symbol -> expression) is applied after a first reduction: an identity in those symbols
    stays one after substituting any expressions for them. Faster than simplify on the large
    expressions of the stages, and as exact."""
    expr = sp.sympify(expr)
    if isinstance(expr, sp.MatrixBase):
        return all(trig_zero(e, sub) for e in expr)
    e = _pythagoras(sp.expand(expand_sin_cos(expr)))
    if sub:
        e = _pythagoras(sp.expand(expand_sin_cos(e.xreplace(sub))))
    if e == 0:
        return True
    num = sp.numer(sp.together(e))
    return _pythagoras(sp.expand(num)) == 0


def rational_point(symbols, fixed=None):
    """An exact point: the symbols, sorted by name, get the distinct rationals 2/3, 3/4, 4/5,
    ... (distinct, so that no two gains coincide by accident); ``fixed`` overrides some."""
    pt = {s: sp.Rational(i + 2, i + 3)
          for i, s in enumerate(sorted(symbols, key=lambda s: s.name))}
    pt.update(fixed or {})
    return pt

def exact_counterexample(expr, point, functions=None):
    """The exact value of expr at ``point``: a refutation's counterexample.

    ``functions`` maps an undefined function (sympy.Function class) to a concrete Lambda (for
    instance a saturation of Definition 3.1). Trigonometric sums are expanded first, so angles
    may be given as atan(p/q) with rational sine and cosine. The value must come out a nonzero
    Rational with every symbol replaced and no Float anywhere: that is an exact proof that the
    difference is not identically zero (``not is_zero`` only shows that simplify gave up).
    Returns the value."""
    e = sp.sympify(expr)
    for f, lam in (functions or {}).items():
        e = e.replace(f, lam)
    e = e.doit()
    pt = {k: sp.sympify(v) for k, v in point.items()}
    assert not any(v.atoms(sp.Float) for v in pt.values()), "the point must be exact, no floats"
    e = e.xreplace(pt).doit()
    value = e if e.is_Rational else sp.simplify(expand_sin_cos(e))
    assert not value.free_symbols, f"point leaves {value.free_symbols} free"
    assert not value.atoms(sp.Float), f"float in the value {value}"
    assert value.is_Rational, f"value {value} is not a rational number: choose another point"
    assert value != 0, "the difference vanishes at this point: choose another point"
    return value


# ------------------------------------------------------------------------------------------
# Independent formulas, written from shared/paper.md with the corrections of docs/errata.md.
# Nothing here comes from derive/: the symbols are made afresh with the names and assumptions
# of the design (bounds real, every other parameter positive), so that an expression of
# derive/ and one of these can be compared symbol for symbol.
BOUND_NAMES = ("tau_Eu_min", "tau_Eu_max", "tau_Ev_min", "tau_Ev_max", "tau_Er_min",
               "tau_Er_max")


def par(name):
    """Parameter symbol: a bound of (8) is real, every mass, damping, gain, weight positive."""
    return sp.Symbol(name, real=True) if name in BOUND_NAMES else sp.Symbol(name, positive=True)


def real(names):
    """Real symbols for a space-separated list of names (a tuple, also for one name)."""
    out = sp.symbols(names, real=True)
    return out if isinstance(out, tuple) else (out,)


class Paper:
    """The design of Sections 2-5 written out from the equations, component by component."""

    def __init__(self):
        q = par
        self.m = q("m_RB") + q("m_A")                       # m = m_RB + m_A, below (33)
        self.J = q("J_RB") + q("J_A")                       # J = J_RB + J_A, below (22)
        self.d_l, self.d_r = q("d_l"), q("d_r")
        self.K1 = sp.diag(q("k11"), q("k12"))               # (29)
        self.K2 = sp.diag(q("k21"), q("k22"))               # (39), K2 = beta_u1 K2bar
        self.k3, self.k4 = q("k3"), q("k4")
        self.beta_u1, self.beta_r1 = q("beta_u1"), q("beta_r1")
        self.rho1, self.rho2, self.rho3 = q("rho1"), q("rho2"), q("rho3")
        lo_hi = [(q(f"tau_E{c}_min"), q(f"tau_E{c}_max")) for c in "uvr"]
        # below (24): D_El = diag((max - min)/2), delta_El = col((max + min)/2), same for r
        self.half = [(hi - lo) / 2 for lo, hi in lo_hi]
        self.mid = [(hi + lo) / 2 for lo, hi in lo_hi]

    @staticmethod
    def Jl(psi):
        """J_l(psi) of (21)."""
        c, s = sp.cos(psi), sp.sin(psi)
        return sp.Matrix([[c, -s], [s, c]])

    def plant(self, psi, u, v, r, tau_u, tau_r, tau_E):
        """(7) in components, with M = diag(m, m, J), D = diag(d_l, d_l, d_r),
        C(nu) nu = col(-m v r, m u r, 0) and J^-1(psi) tau_E = J(psi)^T tau_E:
        returns col(x', y', psi', u', v', r')."""
        c, s = sp.cos(psi), sp.sin(psi)
        tEu, tEv, tEr = tau_E
        m, J = self.m, self.J
        return sp.Matrix([
            c * u - s * v, s * u + c * v, r,
            (m * v * r - self.d_l * u + tau_u + c * tEu + s * tEv) / m,
            (-m * u * r - self.d_l * v - s * tEu + c * tEv) / m,
            (-self.d_r * r + tau_r + tEr) / J])

    def cascade(self, X2, psi, tau_u, tau_r, r, tau_El, tau_Er):
        """(22) with 'r' = ...' (errata 4): X2' and r'."""
        X2_dot = (-self.d_l * X2 + tau_El + self.Jl(psi) * sp.Matrix([tau_u, 0])) / self.m
        return X2_dot, (-self.d_r * r + tau_Er + tau_r) / self.J

    @staticmethod
    def sig(sigma, X):
        return sp.Matrix([sigma(x) for x in X])

    def alpha1(self, X1e, X2d):
        """alpha_1 = -K1 X1e + X1d' (29), X1d' = X2d (23)."""
        return -self.K1 * X1e + X2d

    def Omega(self, sigma, X2e, tau_hat_El, psi_d, tau_ud):
        """col(Omega1, Omega2) = -K2 sigma(X2e) - tau_hat_El + J_l(psi_d) col(tau_ud, 0) (39)."""
        return (-self.K2 * self.sig(sigma, X2e) - tau_hat_El
                + self.Jl(psi_d) * sp.Matrix([tau_ud, 0]))

    @staticmethod
    def tau_u_star(Om, psi):
        """tau_u* = Omega1 cos psi + Omega2 sin psi (40)."""
        return Om[0] * sp.cos(psi) + Om[1] * sp.sin(psi)

    @staticmethod
    def alpha_psi(Om, psi_d):
        """(46): psi_d + atan[(-Omega1 sin psi_d + Omega2 cos psi_d) /
        (Omega1 cos psi_d + Omega2 sin psi_d)]."""
        num = -Om[0] * sp.sin(psi_d) + Om[1] * sp.cos(psi_d)
        den = Om[0] * sp.cos(psi_d) + Om[1] * sp.sin(psi_d)
        return psi_d + sp.atan(num / den)

    @staticmethod
    def A(tau_u, Om, a_psi, psi_e):
        """col(A1, A2) of (44) as corrected in docs/errata.md (item 9):
        A1 = (tau_u* + Omega1 cos a) b1 + Omega2 cos a b2,
        A2 = (tau_u* + Omega2 sin a) b2 + Omega1 sin a b1,
        b1 = (cos psi_e - 1) cos a - sin psi_e sin a,
        b2 = (cos psi_e - 1) sin a + sin psi_e cos a."""
        ca, sa = sp.cos(a_psi), sp.sin(a_psi)
        b1 = (sp.cos(psi_e) - 1) * ca - sp.sin(psi_e) * sa
        b2 = (sp.cos(psi_e) - 1) * sa + sp.sin(psi_e) * ca
        return sp.Matrix([(tau_u + Om[0] * ca) * b1 + Om[1] * ca * b2,
                          (tau_u + Om[1] * sa) * b2 + Om[0] * sa * b1])

    @staticmethod
    def kill(Om, a_psi):
        """The last term of (43)/(45), which (46) sets to zero."""
        w = -sp.sin(a_psi) * Om[0] + sp.cos(a_psi) * Om[1]
        return sp.Matrix([sp.sin(a_psi) * w, -sp.cos(a_psi) * w])

    def alpha_r(self, a_psi, psi_e, psi_d, r_d, tau_ud, dtau_ud):
        """(57) with tau_ud' (errata 12): -k3 psi_e + da_psi/dpsi_d r_d + da_psi/dtau_ud tau_ud'."""
        d = sp.diff
        return -self.k3 * psi_e + d(a_psi, psi_d) * r_d + d(a_psi, tau_ud) * dtau_ud

    def tau_r2(self, a_psi, a_r, psi_d, r_d, tau_ud, dtau_ud, ddtau_ud, tau_rd, tau_hat_Er):
        """tau_r2 of (64), the last partial multiplying tau_ud'' (the print's dot is garbled)."""
        d, J, dr = sp.diff, self.J, self.d_r
        return (dr * (d(a_psi, psi_d) * r_d + d(a_psi, tau_ud) * dtau_ud) - tau_hat_Er
                + J * d(a_r, psi_d) * r_d + d(a_r, r_d) * (-dr * r_d + tau_rd)
                + J * d(a_r, tau_ud) * dtau_ud + J * d(a_r, dtau_ud) * ddtau_ud)

    def tau_r_star(self, r_e, t_r2):
        """tau_r* = beta_r1 tau_r1 + tau_r2, tau_r1 = -k4 r_e (64), (65)."""
        return self.beta_r1 * (-self.k4 * r_e) + t_r2

    def V(self, X1e, X2e, psi_e, r_e):
        """V1 (27), V2 (33), V3 (54), V4 (61)."""
        V1 = (X1e[0]**2 + X1e[1]**2) / 2
        V2 = self.rho1 * V1 + self.m * (X2e[0]**2 + X2e[1]**2) / 2
        V3 = V2 + self.rho2 * psi_e**2 / 2
        V4 = V3 + self.rho3 * self.J * r_e**2 / 2
        return V1, V2, V3, V4

    def observers_sf(self, sigma, X2, r, psi, tau_u, tau_r, xi):
        """(24): tau_hat_Ei = D_i sigma(xi_i + kEl_i m X2_i) + delta_i,
        xi_i' = -kEl_i tau_hat_Ei - kEl_i[-d_l X2_i + (J_l(psi) tau_l)_i];
        tau_hat_Er = Delta_Er sigma(xi_r + k_Er J r) + delta_Er,
        xi_r' = -k_Er tau_hat_Er - k_Er(-d_r r + tau_r). Returns (tau_hat, xi', arguments)."""
        Jt = self.Jl(psi) * sp.Matrix([tau_u, 0])
        k = (par("kEl1"), par("kEl2"))
        hat, dxi, args = [], [], []
        for i in range(2):
            a = xi[i] + k[i] * self.m * X2[i]
            h = self.half[i] * sigma(a) + self.mid[i]
            hat.append(h)
            dxi.append(-k[i] * h - k[i] * (-self.d_l * X2[i] + Jt[i]))
            args.append(a)
        kr = par("kEr")
        a = xi[2] + kr * self.J * r
        h = self.half[2] * sigma(a) + self.mid[2]
        hat.append(h)
        dxi.append(-kr * h - kr * (-self.d_r * r + tau_r))
        args.append(a)
        return sp.Matrix(hat), sp.Matrix(dxi), sp.Matrix(args)

    def observers_of(self, sigma, X1, psi, X2h, r_h, tau_u, tau_r, xi_El, xi_r):
        """(69) with errata 17, 18: per axis i,
        tau_hat_Ei = D_i sigma(xi_Ei + k1El_i X1_i + k2El_i m Xhat2_i) + delta_i,
        xi_Ei' = -k2El_i tau_hat_Ei - k2El_i[-d_l Xhat2_i + (J_l tau_l)_i] - k1El_i Xhat2_i,
        Xhat2' = M_l^-1[-D_l Xhat2 + tau_hat_El + J_l tau_l];
        tau_hat_Er = Delta_Er sigma(xi_r + k1Er psi + k2Er J r_hat) + delta_Er,
        xi_r' = -k2Er tau_hat_Er - k2Er(-d_r r_hat + tau_r) - k1Er r_hat,
        r_hat' = +(1/J)(-d_r r_hat + tau_hat_Er + tau_r).
        Returns (tau_hat, Xhat2', r_hat', xi_El', xi_r', arguments)."""
        Jt = self.Jl(psi) * sp.Matrix([tau_u, 0])
        m = self.m
        hat, dX, dxi, args = [], [], [], []
        for i in range(2):
            k1, k2 = par(f"k1El{i + 1}"), par(f"k2El{i + 1}")
            a = xi_El[i] + k1 * X1[i] + k2 * m * X2h[i]
            h = self.half[i] * sigma(a) + self.mid[i]
            hat.append(h)
            dxi.append(-k2 * h - k2 * (-self.d_l * X2h[i] + Jt[i]) - k1 * X2h[i])
            dX.append((-self.d_l * X2h[i] + h + Jt[i]) / m)
            args.append(a)
        k1, k2 = par("k1Er"), par("k2Er")
        a = xi_r + k1 * psi + k2 * self.J * r_h
        h = self.half[2] * sigma(a) + self.mid[2]
        hat.append(h)
        args.append(a)
        return (sp.Matrix(hat), sp.Matrix(dX), (-self.d_r * r_h + h + tau_r) / self.J,
                sp.Matrix(dxi), -k2 * h - k2 * (-self.d_r * r_h + tau_r) - k1 * r_h,
                sp.Matrix(args))

    def law(self, sigma, X1, psi, X2, r, tau_hat, ref, tauref):
        """tau_u* (40) and tau_r* (65) with every intermediate, from the measured (or estimated)
        X1, psi, X2, r and estimates tau_hat; ref = (x_d, y_d, psi_d, u_d, v_d, r_d),
        tauref = (tau_ud, tau_ud', tau_ud'', tau_rd). alpha_psi and alpha_r are functions of
        (psi_d, tau_ud, tau_hat_El, X2e) and (that, r_d, tau_ud', psi_e) (text above (53),
        (60)): their partials are taken in those coordinates, then evaluated."""
        x_d, y_d, psi_d, u_d, v_d, r_d = ref
        tau_ud, dtau_ud, ddtau_ud, tau_rd = tauref
        X1e = X1 - sp.Matrix([x_d, y_d])                       # (26)
        X2d = self.Jl(psi_d) * sp.Matrix([u_d, v_d])           # (21)
        a1 = self.alpha1(X1e, X2d)                             # (29)
        X2e = X2 - a1                                          # (26)
        z = sp.symbols("z_X2e1 z_X2e2 z_that_u z_that_v z_that_r z_psi_e", real=True)
        Z2e, Zth = sp.Matrix(z[:2]), sp.Matrix(z[2:4])
        Om_z = self.Omega(sigma, Z2e, Zth, psi_d, tau_ud)
        a_psi_z = self.alpha_psi(Om_z, psi_d)
        a_r_z = self.alpha_r(a_psi_z, z[5], psi_d, r_d, tau_ud, dtau_ud)
        t_r2_z = self.tau_r2(a_psi_z, a_r_z, psi_d, r_d, tau_ud, dtau_ud, ddtau_ud, tau_rd, z[4])
        at = {z[0]: X2e[0], z[1]: X2e[1], z[2]: tau_hat[0], z[3]: tau_hat[1], z[4]: tau_hat[2]}
        a_psi = a_psi_z.xreplace(at)
        psi_e = psi - a_psi                                    # (26)
        at[z[5]] = psi_e
        Om = Om_z.xreplace(at)
        a_r = a_r_z.xreplace(at)
        r_e = r - a_r                                          # (52)
        return {"X1e": X1e, "X2e": X2e, "alpha1": a1, "alpha_psi": a_psi, "psi_e": psi_e,
                "alpha_r": a_r, "r_e": r_e, "Omega": Om, "tau_u": self.tau_u_star(Om, psi),
                "tau_r": self.tau_r_star(r_e, t_r2_z.xreplace(at))}

    def cost(self, sigma, X2e, r_e, dVdx, x_dot):
        """docs/cost.md: x = col(tau~_El, tau~_Er, X1e, X2e, psi_e, r_e) (9 entries); G = M_l^-1
        on the X2e rows (5, 6) for v, 1/J on the r_e row (8) for tau_r1;
        R^-1 = diag(K2bar diag(sigma(X2ie)/X2ie), k4/rho3), K2bar = K2/beta_u1;
        u = -R^-1 (L_G V)^T (17), u* = diag(beta_u1 I, beta_r1) u (18), f = x' - G u*,
        l of (20) with beta = beta_u1, W = l + u*^T R u* (72).
        dVdx is the row dV/dx (9 entries), x_dot the closed-loop rates (9 entries)."""
        m, J = self.m, self.J
        G = sp.zeros(9, 3)
        G[5, 0] = G[6, 1] = 1 / m
        G[8, 2] = 1 / J
        K2bar = self.K2 / self.beta_u1
        Rinv = sp.diag(K2bar[0, 0] * sigma(X2e[0]) / X2e[0], K2bar[1, 1] * sigma(X2e[1]) / X2e[1],
                       self.k4 / self.rho3)
        R = Rinv.inv()
        LGV = dVdx * G
        u = -Rinv * LGV.T
        u_star = sp.diag(self.beta_u1, self.beta_u1, self.beta_r1) * u
        f = x_dot - G * u_star
        beta = self.beta_u1
        q = (LGV * Rinv * LGV.T)[0]
        ell = -2 * beta * (dVdx * (f + G * u))[0] + beta * (beta - 2) * q
        uRu = (u_star.T * R * u_star)[0]
        return {"q": q, "ell": ell, "uRu": uRu, "W": ell + uRu, "LGV": LGV, "u": u,
                "u_star": u_star}
