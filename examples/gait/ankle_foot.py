"""AnkleFoot: the foot as a rigid pendulum about the ankle (pythonfmu 0.7 co-simulation FMU).

Inputs   F_ta [N]    TA tendon force (from MyoFEM tendon.force)
         k_ta [N/m]  tendon stiffness dF/dL_MT (from MyoFEM tendon.stiffness; 0 disables
                     the linearised coupling, see below)
         dF_ta [N/s] predicted rate of the force at fixed length (default 0: no
                     extrapolation in time; set by the master, see cosim.py)
Outputs  theta [rad] ankle angle, plantarflexion positive (SPEC §2)
         omega [rad/s], alpha [rad/s²] its rate and acceleration at the end of the step
         mtu_length [m], mtu_velocity [m/s]: L_MT(θ) from the SPEC §2 table and
                     dL/dt = dL/dθ·θ̇ (the mapping lives in this FMU)
         M_ta, M_grav, M_joint, M_ext [N·m] the moments at the end of the step
         F_used [N] the TA force used at the end of the step (see coupling below)
Parameters theta0 [rad], omega0 [rad/s], h_int [s] (largest RK4 sub-step)

Equation of motion (gait_lib.moments): I·θ̈ = −r(θ)·F + m g d cos θ − k_j(θ−θ_j) − c_j θ̇ + M_ext(t).
Over one communication step [t, t+h] the force is
    F(τ, θ) = max(0, F_ta + dF_ta·(τ − t) + k_ta·(L_MT(θ) − L_MT(θ(t))))
i.e. the muscle's force at the start of the step corrected by its tangent stiffness for
the length change the foot makes during the step and optionally extrapolated in time
(k_ta = dF_ta = 0 gives the usual zero-order hold).  Integration: classical RK4 with ceil(h/h_int) equal sub-steps.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real

import gait_lib as gl

_STATE = ("time", "theta", "omega", "F_ta", "k_ta", "dF_ta", "alpha", "mtu_length", "mtu_velocity",
          "M_ta", "M_grav", "M_joint", "M_ext", "F_used", "theta0", "omega0", "h_int")


class AnkleFoot(Fmi2Slave):
    author = "MyoFEM"
    description = "Foot pendulum about the ankle driven by the TA tendon force"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.theta0 = 0.0
        self.omega0 = 0.0
        self.h_int = 5e-4
        self.F_ta = 0.0
        self.k_ta = 0.0
        self.dF_ta = 0.0
        self.time = 0.0
        self.theta = 0.0
        self.omega = 0.0
        self._outputs(None, self.F_ta)
        par, inp, out = Fmi2Causality.parameter, Fmi2Causality.input, Fmi2Causality.output
        fixed = Fmi2Variability.fixed
        for name in ("theta0", "omega0", "h_int"):
            self.register_variable(Real(name, causality=par, variability=fixed))
        for name in ("F_ta", "k_ta", "dF_ta"):
            self.register_variable(Real(name, causality=inp))
        for name in ("theta", "omega", "alpha", "mtu_length", "mtu_velocity",
                     "M_ta", "M_grav", "M_joint", "M_ext", "F_used"):
            self.register_variable(Real(name, causality=out, initial=Fmi2Initial.exact))

    def _outputs(self, l_start, force_at_start, elapsed=0.0):
        th, om = self.theta, self.omega
        l, dl = gl.mtu_length(th)
        f = (force_at_start if l_start is None
             else max(0.0, force_at_start + self.dF_ta * elapsed + self.k_ta * (l - l_start)))
        self.mtu_length, self.mtu_velocity = l, dl * om
        self.M_ta, self.M_grav, self.M_joint, self.M_ext = gl.moments(self.time, th, om, f)
        self.F_used = f
        self.alpha = (self.M_ta + self.M_grav + self.M_joint + self.M_ext) / gl.FOOT_INERTIA

    def exit_initialization_mode(self):
        self.theta, self.omega = self.theta0, self.omega0
        self._outputs(None, self.F_ta)
        return True

    def do_step(self, current_time, step_size):
        self.time = current_time
        l0 = gl.mtu_length(self.theta)[0]
        f0, k, rate = self.F_ta, self.k_ta, self.dF_ta

        def force(t, theta):
            return max(0.0, f0 + rate * (t - current_time) + k * (gl.mtu_length(theta)[0] - l0))

        n = max(1, math.ceil(step_size / self.h_int - 1e-9))
        self.theta, self.omega = gl.rk4_step(current_time, self.theta, self.omega, step_size,
                                             force, n)
        self.time = current_time + step_size
        self._outputs(l0, f0, step_size)
        return all(map(math.isfinite, (self.theta, self.omega)))

    # FMU state: everything the step depends on (pythonfmu's default keeps only variables
    # that have setters, i.e. not the outputs nor the internal time).
    def _get_fmu_state(self):
        return {k: getattr(self, k) for k in _STATE}

    def _set_fmu_state(self, state):
        for k, v in state.items():
            setattr(self, k, v)
