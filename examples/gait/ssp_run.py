"""Runs the .ssp archive with fmpy.ssp.simulate_ssp (fixed-step Jacobi master of fmpy).

fmpy 0.3.32's simulate_ssp starts every connector at 0.0 and sets the inputs from the
connectors before the first step, so MyoFEM would get mtu.length = 0 m (outside its
range: fmi2Error).  ``seeded_inputs`` wraps fmpy.ssp.simulation.instantiate_fmu so that,
right after each FMU is initialised, its input connectors take the FMU's own current
input values (for MyoFEM: mtu.length from the .ssv parameter file).  Nothing else of
simulate_ssp is changed.
"""

import contextlib
import sys
import zipfile
from pathlib import Path

import fmpy.ssp.simulation as sspsim
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssv

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


@contextlib.contextmanager
def seeded_inputs():
    original = sspsim.instantiate_fmu

    def instantiate(component, *args, **kwargs):
        original(component, *args, **kwargs)
        for connector in component.connectors:
            if connector.kind == "input":
                connector.value = sspsim.get_value(component, connector.name)

    sspsim.instantiate_fmu = instantiate
    try:
        yield
    finally:
        sspsim.instantiate_fmu = original


def parameter_set(ssp):
    """The ParameterSet of the archive's resources/AnkleGait.ssv."""
    with zipfile.ZipFile(ssp) as z:
        return read_ssv(z.open("resources/AnkleGait.ssv"))


def run_ssp(ssp, t_end, h):
    with seeded_inputs():
        return simulate_ssp(str(ssp), stop_time=t_end, step_size=h,
                            parameter_set=parameter_set(ssp))
