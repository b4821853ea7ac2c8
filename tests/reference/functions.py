"""The reference counterpart of each generated function, by name: inputs by element name (a
dict of floats), outputs as a dict of lists in the element order of generated/manifest.json."""
from . import lyapunov, model, mpf, observers, workdps

COST = ("V_Sigma", "V_Sigma_dot", "ell", "uRu", "W", "V4", "V4_dot")
NAMES = ("plant", "reference", "controller_sf", "controller_of", "observer_centre_sf",
         "observer_centre_of", "ode_sf", "ode_of", "diagnostics_sf", "diagnostics_of",
         "cost_sf", "cost_of")


def evaluate(fname, sigma, values):
    """Evaluate the reference of generated function ``fname`` at ``values`` (floats by element
    name; every name any input of fname has must be present). Returns {output: [mpf, ...]}."""
    sig = model.sigma(sigma)
    with workdps():
        v = {k: mpf(float(x)) for k, x in values.items()}
        if fname == "plant":
            return {"x_dot": model.plant(v, [v[n] for n in lyapunov.PLANT], v["tau_u"],
                                         v["tau_r"], (v["tau_Eu"], v["tau_Ev"], v["tau_Er"]))}
        if fname == "reference":
            return {"ref_dot": model.reference(v, [v[n] for n in lyapunov.REF], v["tau_ud"],
                                               v["tau_rd"])}
        mode = fname[-2:]
        if fname.startswith("controller_"):
            c = lyapunov.controller(mode, v, sig, v)
            return {"tau": c["tau"], "xi_dot": c["xi_dot"], "tau_hat": c["tau_hat"]}
        if fname.startswith("observer_centre_"):
            if mode == "sf":
                return {"xi0": observers.centre_sf(v, [v[n] for n in lyapunov.PLANT])}
            return {"xi0": observers.centre_of(v, [v[n] for n in lyapunov.PLANT[:3]],
                                               [v[n] for n in lyapunov.OBS["of"]])}
        if fname.startswith("ode_"):
            f = lyapunov.closed_loop(mode, v, sig, v)
            return {"ode": [f[n] for n in lyapunov.state_names(mode)]}
        if fname.startswith("diagnostics_"):
            d = lyapunov.diagnostics(mode, v, sig, v)
            return {k: d[k] for k in ("errors", "alphas", "V", "tau", "tau_hat", "tau_tilde",
                                      "state_tilde", "sigma_args")}
        if fname.startswith("cost_"):
            c = lyapunov.cost(mode, v, sig, v)
            return {"cost": [c[k] for k in COST]}
    raise KeyError(f"no reference for {fname!r}")
