"""Controllers to compare the paper's design with (odin.compare, docs/comparison.md).

Every contender is a callable run at the controller samples t_k = k Ts of the project's
sampled-data loop (odin.baselines.loop): it reads the measurement at t_k (the same sensors as
the paper's design: eta for output feedback, plus nu for state feedback, with the [sensors]
errors), returns (tau_u, tau_r), and the project's plant (odin.departures.plant_over_period:
model (7) or (1), [model_error], [sea], thruster lag) is integrated over the period with that
control held after the [actuators] limits.

- odin.baselines.paper: the paper's controller (the generated step function), as a callable.
- odin.baselines.pid_los: surge-force PI on the along-track error, heading PID fed by
  integral line-of-sight guidance (Fossen 2021).
- odin.baselines.nmpc: nonlinear MPC in CasADi on the nominal plant (7), loads and velocities
  from the paper's observers (69).
"""
