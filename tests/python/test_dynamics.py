"""FootDynamics.fmu (the forward dynamics) through FMPy: validation, the bundled trial's shank
driving the paper's model, and the FMU state round trip."""
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from footcontact_testlib import ROOT

# The paper's model on the trial (see docs/validation.md, "Forward dynamics: dynamics").
PAPER = {
    'spheres.preset': 'foot-model-paper-9',
    'contact.normal_law': 1,
    'normal.hunt_crossley.stiffness': 4.0e4,
    'normal.hunt_crossley.damping': 1.0e3,
    'contact.friction_law': 1,
    'floor.height': 0.0352,
}
INPUTS = {
    'knee.position': ('knee_p', 'xyz'),
    'knee.velocity': ('knee_v', 'xyz'),
    'shank.orientation': ('tibia_q', 'wxyz'),
    'shank.angular_velocity': ('tibia_w', 'xyz'),
}


@pytest.fixture(scope='module')
def shank():
    return np.genfromtxt(ROOT / 'data' / 'walking-overground' / 'shank_right.csv', delimiter=',', names=True)


def start(fmu_path, unzipped, start_time, formulation=1):
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier=md.coSimulation.modelIdentifier, instanceName='dyn')
    fmu.instantiate()
    fmu.setupExperiment(startTime=start_time)
    fmu.enterInitializationMode()
    fmu.setInteger([vr['dynamics.formulation']], [formulation])
    for name, value in PAPER.items():
        if isinstance(value, str):
            fmu.setString([vr[name]], [value])
        elif isinstance(value, int):
            fmu.setInteger([vr[name]], [value])
        else:
            fmu.setReal([vr[name]], [value])
    return fmu, vr


def set_inputs(fmu, vr, shank, k):
    names, values = [], []
    for prefix, (column, parts) in INPUTS.items():
        for p in parts:
            names.append(vr[f'{prefix}.{p}'])
            values.append(float(shank[column + p][k]))
    names += [vr['ankle.angle'], vr['ankle.speed']]
    values += [float(shank['ankle_angle'][k]), float(shank['ankle_speed'][k])]
    fmu.setReal(names, values)


def test_dynamics_mode_simulates_the_bundled_trial(dynamics_fmu_path, dynamics_unzipdir, shank):
    first, last = 134, 1647  # stance 1 (0.267-1.0235 s)
    fmu, vr = start(dynamics_fmu_path, dynamics_unzipdir, shank['time'][first])
    fmu.setReal([vr['mtp.start_angle'], vr['mtp.start_speed']], [float(shank['mtp_angle'][first]), float(shank['mtp_speed'][first])])
    set_inputs(fmu, vr, shank, first)
    fmu.exitInitializationMode()
    out = [vr[n] for n in ('grf.force.y', 'mtp.angle', 'constraint.residual', 'knee.force.y', 'dynamics.hindfoot.position.y')]
    rows = []
    for k in range(first, last):
        set_inputs(fmu, vr, shank, k)
        fmu.doStep(currentCommunicationPoint=float(shank['time'][k]), communicationStepSize=0.0005)
        rows.append(fmu.getReal(out))
    fmu.terminate()
    fmu.freeInstance()
    rows = np.array(rows)
    fy, mtp, residual = rows[:, 0], rows[:, 1], rows[:, 2]
    assert np.all(np.isfinite(rows))
    # Body weight is carried through stance (peak 942 N measured; this model: 875.3 N).
    assert 860 < fy.max() < 890, fy.max()
    assert residual.max() < 1e-9
    # The toes move: the MTP angle spans the measured range's order (-5..20 deg).
    assert np.ptp(mtp) > np.radians(5), np.degrees(np.ptp(mtp))
    assert np.all(np.abs(mtp) < 1.0)


@pytest.mark.parametrize('formulation', [1, 2], ids=['minimal', 'natural'])
def test_dynamics_state_round_trip_continues_bit_identically(dynamics_fmu_path, dynamics_unzipdir, shank, formulation):
    first = 600
    fmu, vr = start(dynamics_fmu_path, dynamics_unzipdir, shank['time'][first], formulation)
    set_inputs(fmu, vr, shank, first)
    fmu.exitInitializationMode()
    out = [vr[n] for n in ('grf.force.y', 'grf.force.x', 'mtp.angle', 'mtp.speed', 'knee.moment.z', 'energy.dissipated_friction')]

    def run(k0, n):
        values = []
        for k in range(k0, k0 + n):
            set_inputs(fmu, vr, shank, k)
            fmu.doStep(currentCommunicationPoint=float(shank['time'][k]), communicationStepSize=0.0005)
            values.append(fmu.getReal(out))
        return values

    run(first, 40)
    state = fmu.getFMUstate()
    serialized = fmu.serializeFMUstate(state)
    reference = run(first + 40, 60)
    fmu.setFMUstate(state)
    again = run(first + 40, 60)
    restored = fmu.deSerializeFMUstate(serialized)
    fmu.setFMUstate(restored)
    from_bytes = run(first + 40, 60)
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)
    fmu.terminate()
    fmu.freeInstance()
    assert np.array(reference).tobytes() == np.array(again).tobytes()
    assert np.array(reference).tobytes() == np.array(from_bytes).tobytes()
    assert np.ptp(np.array(reference)[:, 2]) > 0  # the toes moved meanwhile


def test_the_formulations_agree_and_output_derivatives_follow_the_motion(dynamics_fmu_path, dynamics_unzipdir, shank):
    """Minimal (MTP angle) and natural coordinates give the same outputs through the FMU, and
    fmi2GetRealOutputDerivatives gives d(mtp.angle)/dt = mtp.speed in this mode."""
    first, n = 600, 200
    names = ('grf.force.y', 'toes.force.y', 'mtp.angle', 'mtp.speed', 'knee.force.y', 'knee.moment.z')
    runs = []
    for formulation in (1, 2):
        fmu, vr = start(dynamics_fmu_path, dynamics_unzipdir, shank['time'][first], formulation)
        set_inputs(fmu, vr, shank, first)
        fmu.exitInitializationMode()
        out = [vr[name] for name in names]
        rows, rates = [], []
        for k in range(first, first + n):
            set_inputs(fmu, vr, shank, k)
            fmu.doStep(currentCommunicationPoint=float(shank['time'][k]), communicationStepSize=0.0005)
            rows.append(fmu.getReal(out))
            rates.append(fmu.getRealOutputDerivatives([vr['mtp.angle']], [1])[0])
        fmu.terminate()
        fmu.freeInstance()
        rows = np.array(rows)
        assert np.allclose(rates, rows[:, 3], rtol=1e-6, atol=1e-9), formulation
        runs.append(rows)
    minimal, natural = runs
    assert np.ptp(natural[:, 2]) > 0.05 and natural[:, 1].max() > 50  # the toes move and carry load
    # Largest difference, relative to the output's peak: about 2x the measured (measured: grf
    # 5.8e-7, toes 1.8e-6, MTP angle 4.0e-6, MTP speed 7.0e-5, knee force 1.0e-5, moment 1.7e-5).
    limits = {'grf.force.y': 1.2e-6, 'toes.force.y': 4e-6, 'mtp.angle': 8e-6, 'mtp.speed': 1e-4, 'knee.force.y': 2e-5, 'knee.moment.z': 3.5e-5}
    for i, name in enumerate(names):
        scale = np.abs(natural[:, i]).max()
        assert np.abs(minimal[:, i] - natural[:, i]).max() < limits[name] * scale, (name, np.abs(minimal[:, i] - natural[:, i]).max() / scale)


def test_the_foot_type_parameter_files_in_the_resources(dynamics_fmu_path, dynamics_unzipdir, shank):
    """parameters.file = "foot-types/<type>.json" (resolved against the FMU's resources/): the
    paper's three foot types on stance 1; the stiffer cavus foot peaks highest, the flat lowest
    (as `footcontact dynamics` plots them)."""
    first, last = 134, 1647
    peaks = {}
    for foot in ('flat', 'normal', 'cavus'):
        md = read_model_description(str(dynamics_fmu_path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(dynamics_unzipdir), modelIdentifier=md.coSimulation.modelIdentifier, instanceName=foot)
        fmu.instantiate()
        fmu.setupExperiment(startTime=float(shank['time'][first]))
        fmu.enterInitializationMode()
        fmu.setString([vr['parameters.file']], [f'foot-types/{foot}.json'])
        fmu.setReal([vr['floor.height'], vr['mtp.start_angle'], vr['mtp.start_speed']],
                    [PAPER['floor.height'], float(shank['mtp_angle'][first]), float(shank['mtp_speed'][first])])
        set_inputs(fmu, vr, shank, first)
        fmu.exitInitializationMode()
        fy = []
        for k in range(first, last, 4):
            set_inputs(fmu, vr, shank, k)
            fmu.doStep(currentCommunicationPoint=float(shank['time'][k]), communicationStepSize=float(shank['time'][k + 4] - shank['time'][k]))
            fy.append(fmu.getReal([vr['grf.force.y']])[0])
        fmu.terminate()
        fmu.freeInstance()
        peaks[foot] = max(fy)
    assert peaks['flat'] < peaks['normal'] < peaks['cavus'], peaks
    assert 860 < peaks['normal'] < 890, peaks  # measured 875.2 N (flat 804.4, cavus 984.1)
