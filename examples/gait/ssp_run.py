"""Runs the .ssp archive with fmpy.ssp.simulate_ssp (fixed-step Jacobi master of fmpy).

fmpy 0.3.32's simulate_ssp starts every connector at 0.0 and sets the inputs from the
connectors before the first step, so MyoFEM would get mtu.length = 0 m (outside its
range: fmi2Error) and the foot a zero force.  ``initial_exchange`` wraps
fmpy.ssp.simulation.instantiate_fmu (to know the components) and do_step: before the
very first step of any component, every input connector takes the initial value of the
output it is connected to in SystemStructure.ssd (unconnected inputs: the FMU's own
start value).  This is the usual initial exchange of a co-simulation master; nothing
else of simulate_ssp is changed (fixed step, Jacobi: all components step on the values
of the previous communication point).
"""

import contextlib
import sys
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import fmpy.ssp.simulation as sspsim
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssv

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def connections(ssp):
    """{(end element, end connector): (start element, start connector)} of the SSD."""
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    ns = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
    return {(c.get("endElement"), c.get("endConnector")):
            (c.get("startElement"), c.get("startConnector"))
            for c in root.iter(ns + "Connection")}


@contextlib.contextmanager
def initial_exchange(ssp):
    sources = connections(ssp)
    comps = {}
    orig_inst, orig_step = sspsim.instantiate_fmu, sspsim.do_step
    seeded = []

    def instantiate(component, *args, **kwargs):
        orig_inst(component, *args, **kwargs)
        comps[component.name] = component

    def do_step(component, time, step_size):
        if not seeded:
            seeds = []
            for comp in comps.values():
                for con in comp.connectors:
                    if con.kind == "input":
                        src = sources.get((comp.name, con.name))
                        value = (sspsim.get_value(comps[src[0]], src[1]) if src
                                 else sspsim.get_value(comp, con.name))
                        seeds.append((con, value))
            for con, value in seeds:
                con.value = value
            seeded.append(True)
        orig_step(component, time, step_size)

    sspsim.instantiate_fmu, sspsim.do_step = instantiate, do_step
    try:
        yield
    finally:
        sspsim.instantiate_fmu, sspsim.do_step = orig_inst, orig_step


def parameter_set(ssp):
    """The ParameterSet of the archive's resources/AnkleGait.ssv."""
    with zipfile.ZipFile(ssp) as z:
        return read_ssv(z.open("resources/AnkleGait.ssv"))


def run_ssp(ssp, t_end, h):
    # The archive holds the PythonFMU helper FMUs, loaded into this process: it must end
    # through cosim.exit_skipping_library_teardown (see cosim.pythonfmu_loaded).
    import cosim

    cosim.pythonfmu_loaded = True
    with initial_exchange(ssp):
        return simulate_ssp(str(ssp), stop_time=t_end, step_size=h,
                            parameter_set=parameter_set(ssp))
