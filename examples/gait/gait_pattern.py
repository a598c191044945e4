"""GaitPattern: TA activation over the gait cycle (pythonfmu 0.7 co-simulation FMU).

Output  activation [1]  a(t) of gait_lib.activation (heel-strike and swing bursts),
        phase [1]       gait phase t/T mod 1 (heel strike at 0)
Parameter period [s]    gait-cycle duration T (default 1 s)
The output is the profile at the end of each communication step (the value the
muscle holds over the next step).
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real

import gait_lib as gl


class GaitPattern(Fmi2Slave):
    author = "MyoFEM"
    description = "TA activation pattern over a gait cycle"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.period = gl.GAIT_PERIOD
        self.time = 0.0
        self.activation = gl.activation(0.0, self.period)
        self.phase = 0.0
        self.register_variable(Real("period", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("activation", causality=Fmi2Causality.output,
                                    initial=Fmi2Initial.exact))
        self.register_variable(Real("phase", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def _update(self):
        self.activation = gl.activation(self.time, self.period)
        self.phase = (self.time / self.period) % 1.0

    def exit_initialization_mode(self):
        self._update()
        return True

    def do_step(self, current_time, step_size):
        self.time = current_time + step_size
        self._update()
        return True

    def _get_fmu_state(self):
        return {"time": self.time, "period": self.period, "activation": self.activation,
                "phase": self.phase}

    def _set_fmu_state(self, state):
        for k, v in state.items():
            setattr(self, k, v)
